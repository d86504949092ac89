"""Round-2 features on the simulator's ZY-3-like block: pass-shared jitter with given and
searched frequencies, the RPC-input path (EGSM recovered from the vendor RPCs, CCD joints
detected from the residuals), variance components per image, the side-by-side report."""

from __future__ import annotations

import numpy as np
import pytest

from egsm.core.adjustment import Block, adjust_block
from egsm.core.simulate import simulate_block

NOISE = 0.3


@pytest.fixture(scope="module")
def sim():
    return simulate_block("zy3", None, seed=1, n_tie=3000, noise_px=NOISE)


def truth_rms(sim, models):
    """RMS (px) of model(true ground) - noise-free true image coordinates (the simulator's)."""
    return sim.truth_rms(models)


def test_pass_shared_given_frequencies_close_to_truth(sim):
    per_image = adjust_block(sim, "egsm", dem=True, pass_shared=False)
    shared = adjust_block(sim, "egsm", dem=True, pass_shared=True, jitter_frequencies=[0.6, 0.2])
    e_img, e_sh = truth_rms(sim, per_image.models), truth_rms(sim, shared.models)
    # the target: 0.10 px (the floor of this block is the image noise of its 20 GCPs,
    # test_pass_shared_floor_is_the_gcp_measurement_noise), and a clear gain over the paper model
    assert e_sh < 0.10, e_sh
    assert e_sh < 0.7 * e_img, (e_sh, e_img)
    assert abs(shared.sigma0 - NOISE) / NOISE < 0.05
    # each frequency acts on the axis the simulator gave it (roll 0.6 Hz, pitch 0.2 Hz)
    kept = {(a["frequency_hz"], a["axis"]) for a in shared.jitter_axes if a["kept"]}
    assert kept == {(0.6, "roll"), (0.2, "pitch")}, shared.jitter_axes
    terms = {(t["frequency_hz"], t["axis"]) for ts in shared.jitter.values() for t in ts}
    assert terms == kept
    # the simulated amplitudes: 1 px roll, 0.3 px pitch (nadir focal length 242,857 px)
    amp = {(t["frequency_hz"], t["axis"]): t["amplitude_rad"] * 242_857.0
           for ts in shared.jitter.values() for t in ts}
    assert amp[(0.6, "roll")] == pytest.approx(1.0, abs=0.05), amp
    assert amp[(0.2, "pitch")] == pytest.approx(0.3, abs=0.1), amp


def test_jitter_axes_selection_beats_every_axis(sim, monkeypatch):
    """Terms on axes a frequency does not act on follow the GCP noise (0.2 Hz is seen weakly
    by the tie points: its period nearly divides the 29.45 s between the views)."""
    from egsm.core.adjustment import jitter as jt

    sel = adjust_block(sim, "egsm", dem=True, jitter_frequencies=[0.6, 0.2])
    monkeypatch.setattr(jt, "AXIS_ALPHA", 1.0)  # every term passes
    every = adjust_block(sim, "egsm", dem=True, jitter_frequencies=[0.6, 0.2])
    assert all(a["kept"] for a in every.jitter_axes) and len(every.jitter_axes) == 6
    assert truth_rms(sim, sel.models) < 0.95 * truth_rms(sim, every.models)


def test_pass_shared_auto_finds_the_roll_jitter(sim):
    res = adjust_block(sim, "egsm", dem=True, pass_shared="auto")
    assert res.jitter, res.messages
    f = sorted({t["frequency_hz"] for terms in res.jitter.values() for t in terms})
    # the 1 px roll jitter at 0.6 Hz (fringes of the gapped pass time axis are 1/60 Hz apart)
    assert min(abs(np.array(f) - 0.6)) < 0.004, f
    assert any("margin" in m for m in res.messages)
    assert res.jitter_scan and all(np.isfinite(r["cost"]) for r in res.jitter_scan)
    # the adjusted models carry the jitter
    assert all(m.periodic for m in res.models.values())


def test_rpc_input_path_and_ccd_joints(sim):
    """Only the vendor RPCs: base models recovered from them (one CCD segment each); joints
    found in the residuals lie on true segment joints; figures comparable to the path from
    the nominal physical models."""
    blk = Block.from_simulated(sim, models="rpc")
    assert all(im.model is None for im in blk.images)
    res = adjust_block(blk, "egsm", dem=True, pass_shared=False)
    assert res.converged
    assert abs(res.sigma0 - NOISE) / NOISE < 0.05
    ref = adjust_block(sim, "egsm", dem=True, pass_shared=False)
    for comp in ("XY", "Z"):
        assert res.check_stats[comp]["rmse"] < 1.25 * ref.check_stats[comp]["rmse"], comp
    assert truth_rms(sim, res.models) < 1.3 * truth_rms(sim, ref.models)
    assert res.ccd_nodes, res.messages
    for iid, m in res.models.items():
        cam_true = sim.true_model(iid).camera
        true_joints = [sg.first for sg in cam_true.segments[1:]]
        for j in res.ccd_nodes.get(m.camera.name, []):
            assert min(abs(j - t) for t in true_joints) < 20.0, (iid, j, true_joints)


def test_variance_components_find_the_noisy_image(sim):
    blk = Block.from_simulated(sim)
    rng = np.random.default_rng(11)
    noisy = blk.obs_image == "S2_FWD"
    s = blk.obs_sample.copy()
    l_ = blk.obs_line.copy()
    s[noisy] += rng.normal(0.0, NOISE * np.sqrt(3.0), noisy.sum())  # total sigma 2 x NOISE
    l_[noisy] += rng.normal(0.0, NOISE * np.sqrt(3.0), noisy.sum())
    blk2 = Block(blk.images, blk.obs_point, blk.obs_image, s, l_, blk.obs_sigma, blk.pt_id,
                 blk.pt_lon, blk.pt_lat, blk.pt_h, blk.pt_role, blk.pt_sigma_xy,
                 blk.pt_sigma_h, dem=blk.dem)
    res = adjust_block(blk2, "egsm", dem=True, pass_shared=False)
    vc = res.variance_components
    assert set(vc) == set(sim.image_ids)
    assert vc["S2_FWD"]["sigma_px"] == pytest.approx(2 * NOISE, rel=0.15)
    others = [v["sigma_px"] for k, v in vc.items() if k != "S2_FWD"]
    assert np.allclose(others, NOISE, rtol=0.1), others
    # its weight relative to the others ~ 1/4
    wf = vc["S2_FWD"]["weight_factor"] / np.mean([v["weight_factor"] for k, v in vc.items()
                                                   if k != "S2_FWD"])
    assert wf == pytest.approx(0.25, rel=0.3)


def test_compare_report_side_by_side(sim, tmp_path):
    res = adjust_block(sim, "egsm", dem=True, pass_shared=False, attitude_order=4,
                       compare=True)
    assert res.other is not None and res.other.model == "rfm-affine"
    files = res.write(tmp_path)
    html = (tmp_path / "report.html").read_text()
    assert "Model: egsm" in html and "Model: rfm-affine" in html
    assert html.count("data:image/png;base64") >= 5
    assert any(k.startswith("rfm-affine:model:") for k in files)
    assert (tmp_path / "rfm-affine" / "residuals.csv").is_file()


def test_pass_shared_floor_is_the_gcp_measurement_noise(sim):
    """What is left of the pass-shared model's error (~0.1 px) is the datum: the image noise of
    the 20 GCPs. With their image observations noise-free (everything else unchanged: tie
    points with 0.3 px noise, DEM, the same GCP coordinates) the adjusted models come within
    0.07 px of the true sensors, and the paper's per-image model stays above them."""
    blk = Block.from_simulated(sim)
    ob = sim.observations
    key = {(p, i): k for k, (p, i) in enumerate(zip(ob.point_id, ob.image_id, strict=True))}
    row = np.array([key[(p, i)] for p, i in zip(blk.obs_point, blk.obs_image, strict=True)])
    ctl = np.isin(blk.obs_point, blk.pt_id[blk.pt_role == "control"])
    s, l_ = blk.obs_sample.copy(), blk.obs_line.copy()
    s[ctl], l_[ctl] = ob.sample_true[row[ctl]], ob.line_true[row[ctl]]
    exact = Block(blk.images, blk.obs_point, blk.obs_image, s, l_, blk.obs_sigma, blk.pt_id,
                  blk.pt_lon, blk.pt_lat, blk.pt_h, blk.pt_role, blk.pt_sigma_xy,
                  blk.pt_sigma_h, dem=blk.dem)
    shared = adjust_block(exact, "egsm", dem=True, jitter_frequencies=[0.6, 0.2])
    noisy = adjust_block(blk, "egsm", dem=True, jitter_frequencies=[0.6, 0.2])
    e_exact, e_noisy = truth_rms(sim, shared.models), truth_rms(sim, noisy.models)
    assert e_exact < 0.07, e_exact
    assert e_exact < 0.8 * e_noisy, (e_exact, e_noisy)
