"""``egsm:blockadjustment``: EGSM self-calibration or RFM affine block adjustment of a block."""

from __future__ import annotations

import os

from qgis.core import (
    QgsProcessing,
    QgsProcessingContext,
    QgsProcessingException,
    QgsProcessingOutputFile,
    QgsProcessingOutputNumber,
    QgsProcessingOutputVectorLayer,
    QgsProcessingParameterBoolean,
    QgsProcessingParameterDefinition,
    QgsProcessingParameterEnum,
    QgsProcessingParameterField,
    QgsProcessingParameterFile,
    QgsProcessingParameterFolderDestination,
    QgsProcessingParameterNumber,
    QgsProcessingParameterString,
    QgsProcessingParameterVectorLayer,
    QgsProviderRegistry,
)

from .base import EgsmAlgorithm

#: MODEL enum values in option order (core model names; API forever).
MODELS = ("egsm", "rfm-affine")
_MODEL_TITLES = ("EGSM self-calibration (position/attitude Chebyshev + CCD segment APs)",
                 "RFM affine bias compensation (Grodecki & Dial)")
AFFINE = ("full", "shift")
PASS_SHARED = ("auto", True, False)
#: GCP_SWEEP models (both, in the order of the seed's Tables I and IV)
SWEEP_MODELS = ("rfm-affine", "egsm")


def parse_gcp_sweep(text: str) -> list[int | str]:
    """GCP_SWEEP text ``"0,1,4,8,all"`` -> ``[0, 1, 4, 8, "all"]`` (empty -> ``[]``: off).

    Raises ValueError for anything but comma-separated integers >= 0 and ``all``."""
    out: list[int | str] = []
    for tok in (text or "").replace(";", ",").split(","):
        tok = tok.strip().lower()
        if not tok:
            continue
        if tok == "all":
            out.append("all")
        elif tok.isdigit():
            out.append(int(tok))
        else:
            raise ValueError(tok)
    return out


class BlockAdjustmentAlgorithm(EgsmAlgorithm):
    """Adjust a block folder (exchange format) and write models, residuals, points, report."""

    BLOCK = "BLOCK"
    MODELS_FOLDER = "MODELS_FOLDER"
    GCP_LAYER = "GCP_LAYER"
    GCP_ID_FIELD = "GCP_ID_FIELD"
    GCP_HEIGHT_FIELD = "GCP_HEIGHT_FIELD"
    GCP_ROLE_FIELD = "GCP_ROLE_FIELD"
    GCP_SIGMA_XY = "GCP_SIGMA_XY"
    GCP_SIGMA_H = "GCP_SIGMA_H"
    POINTS_FILE = "POINTS_FILE"
    POINTS_IMAGE = "POINTS_IMAGE"
    OBS_LAYER = "OBS_LAYER"
    OBS_POINT_FIELD = "OBS_POINT_FIELD"
    OBS_IMAGE_FIELD = "OBS_IMAGE_FIELD"
    OBS_SAMPLE_FIELD = "OBS_SAMPLE_FIELD"
    OBS_LINE_FIELD = "OBS_LINE_FIELD"
    OBS_SIGMA_FIELD = "OBS_SIGMA_FIELD"
    GCP_SWEEP = "GCP_SWEEP"
    GCP_SWEEP_CSV = "GCP_SWEEP_CSV"
    MODEL = "MODEL"
    AFFINE = "AFFINE"
    ATTITUDE_ORDER = "ATTITUDE_ORDER"
    CCD_SEGMENTS = "CCD_SEGMENTS"
    PASS_SHARED = "PASS_SHARED"
    CONTROL = "CONTROL"
    USE_DEM = "USE_DEM"
    ROBUST = "ROBUST"
    HUBER = "HUBER"
    VARIANCE_COMPONENTS = "VARIANCE_COMPONENTS"
    COMPARE = "COMPARE"
    OUTPUT_FOLDER = "OUTPUT_FOLDER"
    REPORT = "REPORT"
    SIGMA0 = "SIGMA0"
    N_REJECTED = "N_REJECTED"
    CHECK_RMSE_XY = "CHECK_RMSE_XY"
    CHECK_RMSE_Z = "CHECK_RMSE_Z"
    ITERATIONS = "ITERATIONS"
    POINTS_LAYER = "POINTS_LAYER"
    TIE_POINTS_LAYER = "TIE_POINTS_LAYER"
    RESIDUALS_LAYER = "RESIDUALS_LAYER"

    #: (output, file written by AdjustmentResult.write, result key, style, display name)
    LAYERS = (
        ("POINTS_LAYER", "points.gpkg", "points_gpkg", "control_points",
         "Control and check points"),
        ("TIE_POINTS_LAYER", "tie_points.gpkg", "tie_points_gpkg", "tie_points",
         "Adjusted tie points"),
        ("RESIDUALS_LAYER", "residuals.gpkg", "residuals_gpkg", "residual_vectors",
         "Residual vectors"),
    )

    _name = "blockadjustment"
    _display_name = "Block adjustment (EGSM self-calibration / RFM affine)"
    _group = "Adjustment"
    _group_id = "adjustment"
    _tags = ("bundle", "block", "adjustment", "self-calibration", "rpc", "affine", "jitter",
             "ccd", "tie points", "gcp", "egsm")
    _short_help = (
        "Adjusts a block of satellite images given in the egsm block exchange format (a folder "
        "with images.csv, observations.csv, points.csv; see egsm:simulateblock).\n\n"
        "Model: EGSM self-calibration (seed paper Section V: per image Chebyshev position "
        "offsets and attitude deflections of the line, per sensor piecewise quadratic CCD "
        "segment additional parameters, position/attitude coupling constraints, pseudo-"
        "observations 20 m / 0.01 deg / 1 px) or the RFM affine baseline (image-space shift "
        "or full affine per image). The EGSM of each image is read from "
        "images/<image_id>_egsm.json when present, else recovered from the RPC.\n"
        "Attitude order: 0 = adaptive (raised per image while its residuals along the line "
        "show systematic error).\n"
        "CCD segments: auto (the sensor model's segments, joints detected from the residuals "
        "for single-segment RPC-recovered cameras), a count of equal segments, node positions "
        "in pixels separated by commas, or per-sensor counts SENSOR:count;SENSOR:count (sensor "
        "names of images.csv, e.g. ZY3-NAD:3;ZY3-FWD:4 from the camera's CCD layout); none = "
        "no additional parameters.\n"
        "Pass-shared jitter: one jitter per pass on a pass time axis (vendor line times, or "
        "derived from the recovered orbits when the images' centres lie on one trajectory); "
        "Automatic = on when images share a pass (the core default), with the frequencies "
        "searched by the adjustment cost.\n"
        "Control point ids: comma-separated ids of points.csv used as GCPs (empty = every "
        "point with role control); the other points of points.csv are check points.\n"
        "Use the block DEM: constrain tie-point heights to dem.tif (sigma 5 m).\n"
        "Variance components: estimate the image-coordinate variance of each image and weight "
        "its observations by sigma0^2 / sigma_i^2 (seed Section V-D; on for blocks of two or "
        "more images).\n"
        "Compare: also adjust with the other model (EGSM / RFM affine) and put both side by "
        "side in report.html (the other's files in a sub-folder named after it).\n"
        "Observations layer: image observations from any OGR layer or attribute table "
        "(GeoPackage, CSV, shapefile; no geometry needed) instead of observations.csv (they "
        "replace it): one row per measurement with point id, image id (images.csv), sample and "
        "line in pixels in the convention of observations.csv (GDAL: x right, y down, (0, 0) = "
        "top-left corner of the top-left pixel) and optionally a sigma in pixels (empty = the "
        "layer's field 'sigma' if any, else 1 px). Observations of unknown images, outside "
        "their image or of points seen by one image only are dropped and counted in the log.\n"
        "GCP sweep: after the run, adjust again with both models (RFM affine and EGSM, the same "
        "options) for each number of GCPs of a comma-separated list, e.g. 0,1,4,8,all (GCPs "
        "chosen among the control point ids, or the points with role control: 1 = nearest the "
        "centre, 2-4 = nearest the corners, then farthest-point sampling; the block's check "
        "points are the fixed check set), and write gcp_sweep.csv and gcp_sweep.html (tables "
        "like the seed's Tables I and IV, RMSE plot like its Fig. 8).\n"
        "Outputs: adjusted models (<image_id>_egsm.json, or refined <image_id>_RPC.TXT for "
        "RFM affine), residuals.csv, points.csv, adjustment.gpkg (points and residual "
        "layers), report.html (check-point tables, residual plots, attitude curves), and three "
        "layers loaded styled on completion: points.gpkg (control / check points: residual_px, "
        "error_xy_m, error_z_m), tie_points.gpkg (n_views, sigma_m, residual_px, height) and "
        "residuals.gpkg (one vector per observation along its image residual, 1 px drawn as "
        "200 ground pixels; rejected flag)."
    )

    def initAlgorithm(self, config=None):  # noqa: N802
        self.addParameter(QgsProcessingParameterFile(
            self.BLOCK, self.tr("Block folder"), behavior=QgsProcessingParameterFile.Folder))
        self.addParameter(QgsProcessingParameterFile(
            self.MODELS_FOLDER, self.tr("Base EGSMs: folder of <image_id>_egsm.json (e.g. the "
                                        "output of egsm:recoversensormodel; empty = recover)"),
            behavior=QgsProcessingParameterFile.Folder, optional=True))
        self.addParameter(QgsProcessingParameterVectorLayer(
            self.GCP_LAYER, self.tr("Control/check points layer (any OGR point layer; "
                                    "replaces points.csv rows of the same id)"),
            [QgsProcessing.TypeVectorPoint], optional=True))
        self.addParameter(QgsProcessingParameterField(
            self.GCP_ID_FIELD, self.tr("Point id field (matches observations.csv)"),
            parentLayerParameterName=self.GCP_LAYER, optional=True))
        self.addParameter(QgsProcessingParameterField(
            self.GCP_HEIGHT_FIELD, self.tr("Ellipsoidal height field (m)"),
            parentLayerParameterName=self.GCP_LAYER, type=QgsProcessingParameterField.Numeric,
            optional=True))
        self.addParameter(QgsProcessingParameterField(
            self.GCP_ROLE_FIELD, self.tr("Role field (control | check; empty = all control)"),
            parentLayerParameterName=self.GCP_LAYER, optional=True))
        for key, label in ((self.GCP_SIGMA_XY, "A priori sigma of the layer/.points GCPs, "
                                                "planimetric (m; 0 = default 2 m)"),
                           (self.GCP_SIGMA_H, "A priori sigma of the layer/.points GCPs, "
                                               "height (m; 0 = default 1 m)")):
            p = QgsProcessingParameterNumber(key, self.tr(label),
                                             type=QgsProcessingParameterNumber.Double,
                                             defaultValue=0.0, minValue=0.0)
            p.setFlags(p.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
            self.addParameter(p)
        self.addParameter(QgsProcessingParameterFile(
            self.POINTS_FILE, self.tr("QGIS georeferencer .points file (GCPs of one image; "
                                      "heights from the block DEM)"),
            extension="points", optional=True))
        self.addParameter(QgsProcessingParameterString(
            self.POINTS_IMAGE, self.tr("Image id of the .points file"), optional=True))
        self.addParameter(QgsProcessingParameterVectorLayer(
            self.OBS_LAYER, self.tr("Image observations layer or table (any OGR source; "
                                    "replaces observations.csv)"),
            [QgsProcessing.TypeVector], optional=True))
        for key, label, default in (
                (self.OBS_POINT_FIELD, "Observation point id field", "point_id"),
                (self.OBS_IMAGE_FIELD, "Observation image id field (images.csv ids)",
                 "image_id"),
                (self.OBS_SAMPLE_FIELD, "Sample field (px, x right, as observations.csv)",
                 "sample"),
                (self.OBS_LINE_FIELD, "Line field (px, y down, as observations.csv)", "line"),
                (self.OBS_SIGMA_FIELD, "Sigma field (px; empty = field 'sigma' if present)",
                 None)):
            self.addParameter(QgsProcessingParameterField(
                key, self.tr(label), defaultValue=default,
                parentLayerParameterName=self.OBS_LAYER, optional=True))
        self.addParameter(QgsProcessingParameterEnum(
            self.MODEL, self.tr("Model"), options=[self.tr(t) for t in _MODEL_TITLES],
            defaultValue=0))
        adv = []
        adv.append(QgsProcessingParameterEnum(
            self.AFFINE, self.tr("RFM affine parameters"), options=[self.tr("Full affine"),
                                                                    self.tr("Shift only")],
            defaultValue=0))
        adv.append(QgsProcessingParameterNumber(
            self.ATTITUDE_ORDER, self.tr("Attitude polynomial order (0 = adaptive)"),
            type=QgsProcessingParameterNumber.Integer, defaultValue=0, minValue=0,
            maxValue=20))
        adv.append(QgsProcessingParameterString(
            self.CCD_SEGMENTS,
            self.tr("CCD segments (auto, count, nodes px, SENSOR:count;..., none)"),
            defaultValue="auto"))
        adv.append(QgsProcessingParameterEnum(
            self.PASS_SHARED, self.tr("Pass-shared jitter"),
            options=[self.tr("Automatic"), self.tr("Yes"), self.tr("No")], defaultValue=0))
        adv.append(QgsProcessingParameterString(
            self.CONTROL, self.tr("Control point ids (empty = role control)"),
            defaultValue="", optional=True))
        adv.append(QgsProcessingParameterBoolean(
            self.USE_DEM, self.tr("Use the block DEM as height control of tie points"),
            defaultValue=False))
        adv.append(QgsProcessingParameterBoolean(
            self.ROBUST, self.tr("Reject gross errors"), defaultValue=True))
        adv.append(QgsProcessingParameterBoolean(
            self.HUBER, self.tr("Also down-weight large residuals (Huber; for matched tie "
                                "points)"), defaultValue=False))
        adv.append(QgsProcessingParameterBoolean(
            self.VARIANCE_COMPONENTS, self.tr("Variance components per image"),
            defaultValue=True))
        adv.append(QgsProcessingParameterBoolean(
            self.COMPARE, self.tr("Also run the other model and compare in the report"),
            defaultValue=False))
        adv.append(QgsProcessingParameterString(
            self.GCP_SWEEP, self.tr("GCP sweep: numbers of GCPs, e.g. 0,1,4,8,all (empty = "
                                    "off)"), defaultValue="", optional=True))
        for p in adv:
            p.setFlags(p.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
            self.addParameter(p)
        self.addParameter(QgsProcessingParameterFolderDestination(
            self.OUTPUT_FOLDER, self.tr("Output folder")))
        self.addOutput(QgsProcessingOutputFile(self.REPORT, self.tr("HTML report")))
        self.addOutput(QgsProcessingOutputFile(
            self.GCP_SWEEP_CSV, self.tr("GCP sweep table (gcp_sweep.csv; empty when off)")))
        for key, text in ((self.SIGMA0, "A posteriori sigma0 (px)"),
                          (self.N_REJECTED, "Rejected observations"),
                          (self.CHECK_RMSE_XY, "Check-point RMSE XY (m)"),
                          (self.CHECK_RMSE_Z, "Check-point RMSE Z (m)"),
                          (self.ITERATIONS, "Iterations")):
            self.addOutput(QgsProcessingOutputNumber(key, self.tr(text)))
        for key, _f, _k, _style, title in self.LAYERS:
            self.addOutput(QgsProcessingOutputVectorLayer(
                key, self.tr(title), QgsProcessing.TypeVectorAnyGeometry))

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802
        from ..core.adjustment import adjust_block
        from ..core.adjustment.block import read_block

        folder = self.parameterAsFile(parameters, self.BLOCK, context)
        if not folder or not os.path.isdir(folder):
            raise QgsProcessingException(self.tr("Block folder not found: {}").format(folder))
        models_dir = self.parameterAsFile(parameters, self.MODELS_FOLDER, context) or None
        if models_dir and not os.path.isdir(models_dir):
            raise QgsProcessingException(self.tr(
                "MODELS_FOLDER {} is not a folder.").format(models_dir))
        block = self.run_core(read_block, folder, models_dir=models_dir)
        block = self._extra_points(block, parameters, context, feedback)
        model = MODELS[self.parameterAsEnum(parameters, self.MODEL, context)]
        affine = AFFINE[self.parameterAsEnum(parameters, self.AFFINE, context)]
        order = self.parameterAsInt(parameters, self.ATTITUDE_ORDER, context)
        ccd_txt = (self.parameterAsString(parameters, self.CCD_SEGMENTS, context) or "auto")
        ccd_txt = ccd_txt.strip().lower()
        try:
            if ccd_txt in ("auto", "none"):
                ccd = ccd_txt
            elif ":" in ccd_txt:  # per sensor: "ZY3-NAD:3;ZY3-FWD:4" (sensor names of images.csv)
                raw = self.parameterAsString(parameters, self.CCD_SEGMENTS, context)
                ccd = {}
                for item in raw.replace(";", ",").split(","):
                    if item.strip():
                        name, _, count = item.rpartition(":")
                        ccd[name.strip()] = int(count)
            elif "," in ccd_txt:
                ccd = [float(v) for v in ccd_txt.split(",") if v.strip()]
            else:
                ccd = int(ccd_txt)
        except ValueError as exc:
            raise QgsProcessingException(self.tr(
                "CCD segments must be auto, none, a count, comma-separated node positions (px) or "
                "per-sensor counts SENSOR:count;SENSOR:count; got {!r}").format(ccd_txt)) from exc
        pass_shared = PASS_SHARED[self.parameterAsEnum(parameters, self.PASS_SHARED, context)]
        ctrl_txt = self.parameterAsString(parameters, self.CONTROL, context) or ""
        control = [c.strip() for c in ctrl_txt.split(",") if c.strip()] or None
        use_dem = self.parameterAsBool(parameters, self.USE_DEM, context)
        robust: bool | str = self.parameterAsBool(parameters, self.ROBUST, context)
        if robust and self.parameterAsBool(parameters, self.HUBER, context):
            robust = "huber"
        vce = self.parameterAsBool(parameters, self.VARIANCE_COMPONENTS, context)
        compare = self.parameterAsBool(parameters, self.COMPARE, context)
        sweep_txt = self.parameterAsString(parameters, self.GCP_SWEEP, context) or ""
        try:
            sweep = parse_gcp_sweep(sweep_txt)
        except ValueError as exc:
            raise QgsProcessingException(self.tr(
                "GCP_SWEEP must be empty (off) or comma-separated numbers of GCPs (integers >= "
                "0) and/or all, e.g. 0,1,4,8,all; got {!r}").format(sweep_txt)) from exc
        n_cand = len(control) if control else int(sum(r == "control" for r in block.pt_role))
        too_many = [c for c in sweep if c != "all" and c > n_cand]
        if too_many:
            raise QgsProcessingException(self.tr(
                "GCP_SWEEP asks for {} GCPs but the block has {} candidate GCPs (control "
                "point ids or points with role control); use at most {} or all.").format(
                    max(too_many), n_cand, n_cand))
        out = self.parameterAsFileOutput(parameters, self.OUTPUT_FOLDER, context)
        if not out:
            raise QgsProcessingException(self.tr("No output folder given (OUTPUT_FOLDER)."))
        os.makedirs(out, exist_ok=True)
        feedback.pushInfo(self.tr("Adjusting {} with the {} model").format(folder, model))
        cfb = self.core_feedback(feedback)
        options = dict(affine=affine, attitude_order=order or None, ccd_segments=ccd,
                       pass_shared=pass_shared, dem=True if use_dem else None, robust=robust,
                       variance_components=vce or False)
        res = self.run_core(adjust_block, block, model, control=control, compare=compare,
                            feedback=cfb.scaled(0, 50) if sweep else cfb, **options)
        files = res.write(out)
        s = res.summary()
        for m in res.messages:
            feedback.pushInfo(m)
        feedback.pushInfo(self.tr(
            "sigma0 {:.4f} px, {} iterations, {} rejected observations; check points: RMSE XY "
            "{:.3f} m, Z {:.3f} m").format(res.sigma0, res.iterations, s["n_rejected"],
                                          res.check_stats["XY"]["rmse"],
                                          res.check_stats["Z"]["rmse"]))
        sweep_csv = ""
        if sweep:
            from ..core.adjustment.sweep import gcp_sweep

            feedback.pushInfo(self.tr("GCP sweep ({}) with {}").format(
                ",".join(map(str, sweep)), " and ".join(SWEEP_MODELS)))
            sw = self.run_core(gcp_sweep, block, sweep, SWEEP_MODELS, candidates=control,
                               feedback=cfb.scaled(50, 100), **options)
            sweep_csv = sw.to_csv(os.path.join(out, "gcp_sweep.csv"))
            sw.write_report(os.path.join(out, "gcp_sweep.html"))
            for r in sw.rows:
                feedback.pushInfo(self.tr(
                    "  {} {:>8} GCPs: check RMSE XY {:.3f} m, Z {:.3f} m{}").format(
                        r.model, r.label, r.check["XY"]["rmse"], r.check["Z"]["rmse"],
                        "" if r.converged else f" (not converged: {r.reason})"))
            feedback.pushInfo(self.tr("GCP sweep table: {} (GCP_SWEEP_CSV), report {}").format(
                sweep_csv, os.path.join(out, "gcp_sweep.html")))
        layers = {}
        self._layer_styles = {}
        for key, fname, rkey, style, title in self.LAYERS:
            path = files.get(rkey) or os.path.join(out, fname)
            uri = f"{path}|layername={fname[:-5]}"
            layers[key] = uri
            context.addLayerToLoadOnCompletion(uri, QgsProcessingContext.LayerDetails(
                self.tr(title), context.project(), key))
            self._layer_styles[uri] = (style, self.tr(title))
        return {
            **layers,
            self.OUTPUT_FOLDER: out,
            self.REPORT: files.get("report", ""),
            self.GCP_SWEEP_CSV: sweep_csv,
            self.SIGMA0: res.sigma0,
            self.N_REJECTED: s["n_rejected"],
            self.CHECK_RMSE_XY: res.check_stats["XY"]["rmse"],
            self.CHECK_RMSE_Z: res.check_stats["Z"]["rmse"],
            self.ITERATIONS: res.iterations,
        }

    def postProcessAlgorithm(self, context, feedback):  # noqa: N802
        """Main thread: style the three result layers when they are loaded."""
        from ..egsm_plugin.postprocessors import StylePostProcessor

        for uri, (style, title) in getattr(self, "_layer_styles", {}).items():
            if context.willLoadLayerOnCompletion(uri):
                context.layerToLoadOnCompletionDetails(uri).setPostProcessor(
                    StylePostProcessor.create(style, title))
        return {}

    def _extra_points(self, block, parameters, context, feedback):
        """Merge GCP_LAYER / POINTS_FILE control points into the block (clear messages)."""
        from ..core.adjustment.block import read_point_layer, read_qgis_points

        sig = {k: (self.parameterAsDouble(parameters, p, context) or float("nan"))
               for k, p in (("sigma_xy", self.GCP_SIGMA_XY), ("sigma_h", self.GCP_SIGMA_H))}

        layer = (self.parameterAsVectorLayer(parameters, self.GCP_LAYER, context)
                 if parameters.get(self.GCP_LAYER) else None)
        if layer is not None:
            idf = self.parameterAsString(parameters, self.GCP_ID_FIELD, context) or "point_id"
            hf = self.parameterAsString(parameters, self.GCP_HEIGHT_FIELD, context) or "height"
            rf = self.parameterAsString(parameters, self.GCP_ROLE_FIELD, context) or None
            path, lname = self._ogr_source(layer, self.GCP_LAYER)
            pts = self.run_core(read_point_layer, path, layer=lname,
                                point_field=idf, image_field=None, sample_field=None,
                                line_field=None, height_field=hf, role_field=rf)
            if not rf:
                pts.pop("role", None)
            block = self.run_core(block.with_points, pts, **sig)
            feedback.pushInfo(self.tr("{} points from {} (GCP_LAYER)").format(
                len(pts["point_id"]), layer.name()))
        block = self._observation_layer(block, parameters, context, feedback)
        pfile = self.parameterAsFile(parameters, self.POINTS_FILE, context)
        if pfile:
            image_id = self.parameterAsString(parameters, self.POINTS_IMAGE, context)
            if not image_id:
                raise QgsProcessingException(self.tr(
                    "POINTS_FILE needs POINTS_IMAGE: the image id (images.csv) its GCPs were "
                    "measured on."))
            if block.dem is None:
                raise QgsProcessingException(self.tr(
                    "A .points file has no heights: put the block DEM (dem.tif) in the block "
                    "folder."))
            from ..core.dem import DemHeightSource

            dem = block.dem if hasattr(block.dem, "heights") else self.run_core(
                DemHeightSource, block.dem, "ellipsoid")
            gcps = self.run_core(read_qgis_points, pfile, image_id, height=dem)
            block = self.run_core(block.with_points, gcps, gcps, **sig)
            feedback.pushInfo(self.tr("{} GCPs of {} from {} (POINTS_FILE)").format(
                len(gcps["point_id"]), image_id, pfile))
        return block

    @staticmethod
    def _ogr_source(layer, key):
        """(file path, layer name or None) of a file-based vector layer, for the OGR readers."""
        uri = QgsProviderRegistry.instance().decodeUri(layer.providerType(), layer.source())
        path = uri.get("path") or layer.source().split("|", 1)[0]
        if path.startswith("file://"):
            path = path[7:].split("?", 1)[0]
        if not os.path.isfile(path):
            raise QgsProcessingException(
                f"{key}: the layer {layer.name()!r} ({layer.providerType()} provider) is not a "
                "file OGR can read; save it as a GeoPackage, CSV or shapefile and give that.")
        return path, (uri.get("layerName") or None)

    def _observation_layer(self, block, parameters, context, feedback):
        """Replace the block's observations by those of OBS_LAYER (drops counted)."""
        from ..core.adjustment.block import read_observation_layer

        if not parameters.get(self.OBS_LAYER):
            return block
        layer = self.parameterAsVectorLayer(parameters, self.OBS_LAYER, context)
        if layer is None:
            raise QgsProcessingException(self.tr("OBS_LAYER: cannot load {!r}.").format(
                parameters.get(self.OBS_LAYER)))
        names = {}
        for key, default in ((self.OBS_POINT_FIELD, "point_id"),
                             (self.OBS_IMAGE_FIELD, "image_id"),
                             (self.OBS_SAMPLE_FIELD, "sample"), (self.OBS_LINE_FIELD, "line")):
            names[key] = self.parameterAsString(parameters, key, context) or default
        sigma = self.parameterAsString(parameters, self.OBS_SIGMA_FIELD, context) or None
        if sigma is None and "sigma" in [f.name().lower() for f in layer.fields()]:
            sigma = "sigma"
        path, lname = self._ogr_source(layer, self.OBS_LAYER)
        obs = self.run_core(
            read_observation_layer, path, layer=lname, point_field=names[self.OBS_POINT_FIELD],
            image_field=names[self.OBS_IMAGE_FIELD], sample_field=names[self.OBS_SAMPLE_FIELD],
            line_field=names[self.OBS_LINE_FIELD], sigma_field=sigma)
        n_before = len(block.messages)
        block = self.run_core(block.with_observations, *obs, source=layer.name())
        feedback.pushInfo(self.tr("{} observations from {} (OBS_LAYER), {} usable").format(
            len(obs[0]), layer.name(), block.n_observations))
        for m in block.messages[n_before:]:
            feedback.pushInfo(m)
        return block
