"""Desktop check of the egsm plugin, run *inside* QGIS desktop (``iface`` available).

Started by ``scripts/desktop_check.sh`` (``xvfb-run -a qgis --nologo --code <this file>``
with a private, throw-away profile in which the plugin is enabled); QGIS executes this file with
``exec(open(path).read())`` right before its event loop starts, so there is no ``__file__`` and the
configuration comes from environment variables:

``EGSM_DESKTOP_INPUT``   image with RPC metadata to run ``egsm:rpcfootprint`` on (required)
``EGSM_DESKTOP_RESULT``  JSON result file to write (required)
``EGSM_DESKTOP_PNG``     screenshot of the map canvas (default: next to the JSON file)
``EGSM_DESKTOP_OUTDIR``  folder of the algorithm outputs (default: the JSON file's folder)
``EGSM_DESKTOP_STYLE``   the QML the loaded footprint layer must be styled with (reference)
``EGSM_DESKTOP_TIMEOUT`` watchdog in seconds (default 75): on expiry the JSON gets
                         ``"error": "watchdog timeout"`` and QGIS is killed with exit code 3.

What it checks (every item lands in the JSON; nothing is asserted here, ``tests/qgis/
test_desktop.py`` asserts):

1. the ``egsm`` plugin is active, its provider is in the Processing registry with every algorithm
   of ``processing_provider.provider.ALGORITHMS``, and those algorithms are listed in the
   Processing toolbox tree (the dock's model);
2. ``egsm:rpcfootprint`` runs through ``QgsProcessingAlgRunnerTask`` on the task manager - the code
   path of the toolbox dialog (``AlgorithmDialog.runAlgorithm``): a ``dataobjects.createContext``
   context, the output as ``QgsProcessingOutputLayerDefinition(path, QgsProject.instance())``
   ("open output file after running"), then ``handleAlgorithmResults`` when ``executed`` fires.
   Progress reports are recorded with the thread they come from (the algorithm must run on a
   worker thread);
3. the same algorithm through the real toolbox dialog (``processing.createAlgorithmDialog`` +
   ``runAlgorithm()``), output ``TEMPORARY_OUTPUT``;
4. both result layers are in the project, renamed and styled by ``StylePostProcessor``: the
   renderer and symbol-layer properties equal those of the reference QML loaded on a scratch layer;
5. a screenshot of the map canvas zoomed on the footprint (``iface.mapCanvas().saveAsImage``).

Modal dialogs that pop up (a message box would block the run) are closed and recorded under
``modal_dialogs``; QGIS message-log warnings under ``log``. QGIS quits with
``QgsApplication.exit`` (0 when no step raised, 1 otherwise).
"""

# ruff: noqa: N802  (Qt slot names)


def _egsm_desktop_check() -> None:
    import json
    import os
    import threading
    import time
    import traceback

    from qgis.core import (
        Qgis,
        QgsApplication,
        QgsProcessingAlgRunnerTask,
        QgsProcessingFeedback,
        QgsProcessingOutputLayerDefinition,
        QgsProject,
        QgsVectorLayer,
    )
    from qgis.PyQt.QtCore import QCoreApplication, Qt, QTimer
    from qgis.PyQt.QtGui import QImage
    from qgis.PyQt.QtWidgets import QApplication, QMessageBox
    from qgis.utils import active_plugins, iface, plugins

    t_start = time.monotonic()
    src = os.environ.get("EGSM_DESKTOP_INPUT", "")
    result_path = os.environ["EGSM_DESKTOP_RESULT"]
    out_dir = os.environ.get("EGSM_DESKTOP_OUTDIR") or os.path.dirname(result_path)
    png_path = os.environ.get("EGSM_DESKTOP_PNG") or os.path.join(
        os.path.dirname(result_path), "desktop_canvas.png")
    style_qml = os.environ.get("EGSM_DESKTOP_STYLE", "")
    timeout_s = float(os.environ.get("EGSM_DESKTOP_TIMEOUT", "75"))
    os.makedirs(out_dir, exist_ok=True)
    os.makedirs(os.path.dirname(png_path) or ".", exist_ok=True)

    result: dict = {
        "qgis_version": Qgis.QGIS_VERSION,
        "input": src,
        "iface": iface is not None,
        "steps": [],
        "modal_dialogs": [],
        "log": [],
        "error": None,
    }
    lock = threading.Lock()

    def write_result() -> None:
        with lock:
            result["elapsed_s"] = round(time.monotonic() - t_start, 2)
            tmp = result_path + ".part"
            with open(tmp, "w", encoding="utf-8") as fh:
                json.dump(result, fh, indent=1, default=str)
            os.replace(tmp, result_path)

    # -- watchdog: a plain thread, so that it fires even if the main thread is blocked ----------
    def watchdog() -> None:
        result["error"] = f"watchdog timeout after {timeout_s:g} s"
        try:
            write_result()
        finally:
            os._exit(3)

    dog = threading.Timer(timeout_s, watchdog)
    dog.daemon = True
    dog.start()

    # -- modal dialogs would block: close and record them ---------------------------------------
    def close_modals() -> None:
        widget = QApplication.activeModalWidget()
        if widget is None:
            return
        entry = {"class": type(widget).__name__, "title": widget.windowTitle()}
        if isinstance(widget, QMessageBox):
            entry["text"] = widget.text()
        result["modal_dialogs"].append(entry)
        widget.close()

    modal_timer = QTimer()
    modal_timer.setInterval(250)
    modal_timer.timeout.connect(close_modals)
    modal_timer.start()

    # -- QGIS message log (warnings and worse; capped) ------------------------------------------
    def on_message(message, tag, level) -> None:
        if level >= Qgis.Warning and len(result["log"]) < 50:
            result["log"].append({"tag": tag, "level": int(level), "message": message[:500]})

    QgsApplication.messageLog().messageReceived.connect(on_message)

    def pump_until(predicate, timeout: float) -> bool:
        """Run the event loop until ``predicate()`` is true (False on timeout)."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            QCoreApplication.processEvents()
            time.sleep(0.01)
        return True

    def step(name: str, **info) -> None:
        result["steps"].append({"name": name, "t_s": round(time.monotonic() - t_start, 2), **info})
        write_result()

    def symbol_summary(layer) -> dict:
        """Renderer type and the symbol layers' class + properties (what a QML sets)."""
        renderer = layer.renderer()
        out = {"renderer": renderer.type() if renderer else None, "symbol_layers": []}
        symbol = renderer.symbol() if renderer is not None and hasattr(renderer, "symbol") else None
        if symbol is not None:
            for i in range(symbol.symbolLayerCount()):
                sl = symbol.symbolLayer(i)
                out["symbol_layers"].append({"class": sl.layerType(), "props": sl.properties()})
            out["opacity"] = symbol.opacity()
        return out

    def layer_summary(layer) -> dict:
        ext = layer.extent()
        return {
            "id": layer.id(),
            "name": layer.name(),
            "valid": layer.isValid(),
            "source": layer.source(),
            "provider": layer.providerType(),
            "crs": layer.crs().authid(),
            "feature_count": layer.featureCount(),
            "extent": [ext.xMinimum(), ext.yMinimum(), ext.xMaximum(), ext.yMaximum()],
            "style": symbol_summary(layer),
            "in_layer_tree": QgsProject.instance().layerTreeRoot().findLayer(layer.id())
            is not None,
        }

    def quit_qgis(code: int) -> None:
        """Quit cleanly: QGIS 3.22 crashes in ~QgisApp (QgisApp::setMapStyleDockLayer) when it
        still holds layers at QgsApplication.exit, so empty the project first."""
        project = QgsProject.instance()
        project.clear()
        project.setDirty(False)  # no "save changes?" question on quit
        QTimer.singleShot(0, lambda: QgsApplication.exit(code))

    def main() -> None:
        exit_code = 1
        try:
            # Window size. While the project is empty the welcome page hides the canvas (about
            # 100x30 px); it is laid out once layers are loaded (waited for before the screenshot).
            iface.mainWindow().resize(1200, 900)
            iface.mainWindow().show()
            QCoreApplication.processEvents()

            # 1. plugin, provider, registry, toolbox ---------------------------------------
            import processing
            from processing.gui.Postprocessing import handleAlgorithmResults
            from processing.tools import dataobjects

            result["active_plugins"] = sorted(active_plugins)
            result["plugin_loaded"] = "egsm" in plugins
            registry = QgsApplication.processingRegistry()
            prov = registry.providerById("egsm")
            result["provider"] = None if prov is None else {
                "id": prov.id(), "name": prov.name(), "long_name": prov.longName(),
                "algorithms": sorted(a.id() for a in prov.algorithms())}
            try:
                from egsm.processing_provider.provider import ALGORITHMS

                result["expected_algorithms"] = sorted(f"egsm:{c._name}" for c in ALGORITHMS)
            except Exception:  # recorded; the test asserts on it
                result["expected_algorithms"] = None
                result["expected_algorithms_error"] = traceback.format_exc()
            tree = plugins["processing"].toolbox.algorithmTree
            model = tree.model()
            in_toolbox = []

            def walk(parent) -> None:
                for row in range(model.rowCount(parent)):
                    index = model.index(row, 0, parent)
                    alg = tree.algorithmForIndex(index)
                    if alg is not None and alg.provider() is not None \
                            and alg.provider().id() == "egsm":
                        in_toolbox.append(alg.id())
                    walk(index)

            walk(tree.rootIndex())
            result["toolbox_algorithms"] = sorted(set(in_toolbox))
            step("registry")

            style_ref = None
            if style_qml:
                ref = QgsVectorLayer("Polygon?crs=EPSG:4326", "reference", "memory")
                message, ok = ref.loadNamedStyle(style_qml)
                style_ref = symbol_summary(ref) if ok else {"error": message}
            result["style_reference"] = style_ref

            # 2. the dialog's task path, explicit -----------------------------------------
            alg_id = "egsm:rpcfootprint"
            alg = registry.createAlgorithmById(alg_id)
            feedback = QgsProcessingFeedback()
            context = dataobjects.createContext(feedback)
            out_gpkg = os.path.join(out_dir, "desktop_footprints.gpkg")
            params = {"INPUT": [src],
                      "OUTPUT": QgsProcessingOutputLayerDefinition(out_gpkg,
                                                                   QgsProject.instance())}
            progress: list = []
            main_thread = threading.main_thread()
            feedback.progressChanged.connect(
                lambda p: progress.append(
                    (float(p), threading.current_thread() is not main_thread)),
                Qt.DirectConnection)
            done: dict = {}

            def on_executed(ok, res) -> None:
                done["ok"], done["results"] = bool(ok), dict(res)
                # what AlgorithmDialog.finish does: load the results, run post-processors
                done["loaded"] = bool(handleAlgorithmResults(alg, context, feedback, False, res))

            task = QgsProcessingAlgRunnerTask(alg, params, context, feedback)
            task.executed.connect(on_executed)
            QgsApplication.taskManager().addTask(task)
            finished = pump_until(lambda: "loaded" in done, 30.0)
            task_layer = None
            if finished and done["ok"]:
                task_layer = QgsProject.instance().mapLayer(done["results"].get("OUTPUT", ""))
                if task_layer is None:  # a file output is loaded under a new id
                    matches = [lyr for lyr in QgsProject.instance().mapLayers().values()
                               if lyr.source().split("|")[0] == out_gpkg]
                    task_layer = matches[0] if matches else None
            result["task"] = {
                "finished": finished,
                "ok": done.get("ok"),
                "results": done.get("results"),
                "loaded": done.get("loaded"),
                "progress_reports": len(progress),
                "progress_on_worker_thread": sum(1 for _p, worker in progress if worker),
                "max_progress": max((p for p, _w in progress), default=None),
                "layer": layer_summary(task_layer) if task_layer is not None else None,
            }
            step("task")

            # 3. the real toolbox dialog -----------------------------------------------------
            before = set(QgsProject.instance().mapLayers())
            dialog = processing.createAlgorithmDialog(
                alg_id, {"INPUT": [src], "OUTPUT": "TEMPORARY_OUTPUT"})
            dlg_done: dict = {}
            dialog.algorithmFinished.connect(
                lambda ok, res: dlg_done.update(ok=bool(ok), results=dict(res)))
            dialog.show()
            QCoreApplication.processEvents()
            dialog.runAlgorithm()
            dlg_finished = pump_until(lambda: "ok" in dlg_done, 30.0)
            new_layers = [QgsProject.instance().mapLayer(i)
                          for i in set(QgsProject.instance().mapLayers()) - before]
            result["dialog"] = {
                "finished": dlg_finished,
                "ok": dlg_done.get("ok"),
                "results": dlg_done.get("results"),
                "layers": [layer_summary(lyr) for lyr in new_layers],
            }
            dialog.close()
            step("dialog")

            # 4. screenshot of the canvas zoomed on the footprint ----------------------------
            canvas = iface.mapCanvas()
            target = task_layer if task_layer is not None else (new_layers or [None])[0]
            if target is not None:
                QgsProject.instance().setCrs(target.crs())
                ext = target.extent()
                canvas.setExtent(ext.buffered(0.25 * max(ext.width(), ext.height())))
            result["canvas_laid_out"] = pump_until(lambda: canvas.width() > 400, 10.0)
            rendered: dict = {}
            canvas.mapCanvasRefreshed.connect(lambda: rendered.update(done=True))
            canvas.refresh()
            result["canvas_rendered"] = pump_until(lambda: "done" in rendered, 20.0)
            canvas.waitWhileRendering()
            canvas.saveAsImage(png_path)
            image = QImage(png_path)
            result["screenshot"] = {
                "path": png_path,
                "exists": os.path.isfile(png_path),
                "width": image.width(),
                "height": image.height(),
                "canvas_size": [canvas.width(), canvas.height()],
                "canvas_layers": [lyr.name() for lyr in canvas.layers()],
            }
            step("screenshot")
            exit_code = 0
        except Exception:  # the traceback goes to the JSON, for the test
            result["error"] = traceback.format_exc()
        finally:
            modal_timer.stop()
            result["exit_code"] = exit_code
            write_result()
            dog.cancel()
            quit_qgis(exit_code)

    # the script runs before QGIS enters its event loop: start once the loop is running
    QTimer.singleShot(200, main)
    # keep the timers and closures alive after this function returns
    QgsApplication.instance().setProperty("egsm_desktop_check_active", True)
    _egsm_desktop_check.keep = (modal_timer, dog, main, on_message)  # type: ignore[attr-defined]


_egsm_desktop_check()
