"""Hand-eye self-check: consistent views pass, a deliberate hand-eye error is flagged (twin + CLI)."""

from __future__ import annotations

import numpy as np
import pytest

from roboseg.calib.handeye_check import pair_offset
from roboseg_app.cli import main

FAST = ["--set", "sim.render_scale=0.25"]  # 160 x 120 renders keep the check to ~2 s


def _box_cloud(rng):
    """Points and outward normals of a 6 cm box standing on a patch of table: surfaces facing every direction."""
    pts, nrm = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            if axis == 2 and sign < 0:
                continue
            uv = rng.uniform(-0.03, 0.03, (800, 2))
            p = np.insert(uv, axis, sign * 0.03, axis=1) + [0, 0, 0.03]
            n = np.zeros((800, 3))
            n[:, axis] = sign
            pts.append(p)
            nrm.append(n)
    table = np.column_stack([rng.uniform(-0.1, 0.1, (2000, 2)), np.zeros(2000)])
    table = table[np.max(np.abs(table[:, :2]), axis=1) > 0.035]
    pts.append(table)
    nrm.append(np.tile([0.0, 0.0, 1.0], (len(table), 1)))
    return np.vstack(pts), np.vstack(nrm)


def test_pair_offset_recovers_a_known_shift():
    rng = np.random.default_rng(0)
    P, N = _box_cloud(rng)
    shift = np.array([0.004, -0.003, 0.002])
    Q = P + shift + rng.normal(0, 3e-4, P.shape)  # a second view: shifted, with depth noise
    t, n = pair_offset(P, N, Q, N)
    assert n > 1000
    assert np.linalg.norm(t - shift) < 3e-4


def test_pair_offset_on_a_plane_reports_only_what_it_can_see():
    rng = np.random.default_rng(1)
    P = np.column_stack([rng.uniform(-0.1, 0.1, (3000, 2)), np.zeros(3000)])
    N = np.tile([0.0, 0.0, 1.0], (3000, 1))
    t, _ = pair_offset(P, N, P + [0.005, 0.0, 0.002], N)
    assert t[2] == pytest.approx(0.002, abs=2e-4) and abs(t[0]) < 1e-9  # sliding along the plane is unobservable


@pytest.mark.slow
def test_cli_ok_without_hand_eye_error(capsys):
    code = main(FAST + ["calib", "check", "--object", "mug", "--seed", "0", "--hand-eye-error-mm", "0"])
    out = capsys.readouterr().out
    assert code == 0 and out.startswith("ok: views agree")
    score = float(out.split("roll-flipped views ")[1].split(" mm")[0])
    assert score < 1.0  # perfect calibration: the views agree to depth-noise level


@pytest.mark.slow
def test_cli_flags_a_10_mm_hand_eye_error(capsys):
    code = main(FAST + ["calib", "check", "--object", "mug", "--seed", "0", "--hand-eye-error-mm", "10", "--json"])
    import json

    res = json.loads(capsys.readouterr().out)
    assert code == 1 and not res["ok"]
    assert res["score_mm"] > 2 * res["threshold_mm"]
    assert res["meta"]["simulated_hand_eye_error_mm"] == pytest.approx(10.0)
    assert len([p for p in res["pairs"] if p["roll_pair"]]) == 4


def test_cli_refuses_error_injection_on_the_real_cell(capsys):
    code = main(["--set", "profile=real", "calib", "check", "--hand-eye-error-mm", "5"])
    assert code == 2 and "twin only" in capsys.readouterr().err
