"""Preflight: devices connected (in ``setup()``), joint readings sane, config consistent, models reachable."""

from __future__ import annotations

import logging
import urllib.error
import urllib.request

import numpy as np
from py_trees.common import Status

from roboseg.errors import DeviceError
from trees import keys
from trees.behaviours.base import JobBehaviour

log = logging.getLogger(__name__)

# Timeout (s) of the endpoint reachability probe; the discovery itself has its own timeouts and retries.
ENDPOINT_PROBE_TIMEOUT_S = 3.0


def probe_endpoint(base_url: str, timeout_s: float = ENDPOINT_PROBE_TIMEOUT_S) -> str | None:
    """None when something answers HTTP at ``{base_url}/models``, else why not."""
    url = base_url.rstrip("/") + "/models"
    try:
        with urllib.request.urlopen(url, timeout=timeout_s):
            return None
    except urllib.error.HTTPError:
        return None  # a server answered (auth errors show up, with their fix, in the discovery itself)
    except (urllib.error.URLError, OSError) as exc:
        return f"nothing answers at {url}: {getattr(exc, 'reason', exc)}"


class Preflight(JobBehaviour):
    """Connects the cell in ``setup()``; when ticked, checks the devices, the joint readings and the backends.

    Problems that a later fallback covers (VLM endpoint down, AnyGrasp missing) are warnings in the feedback;
    problems nothing can recover from (a device not connected, joint readings outside the limits, a segmenter
    checkpoint missing) are FAILURE.
    """

    READS = (keys.REQUEST,)
    WRITES = (keys.PREFLIGHT,)
    STAGE = "preflight"
    SUMMARY = "devices, joints, config, model endpoints"

    def setup(self, **kwargs) -> None:
        if self.ctx is None:  # rendering the tree without a cell
            return
        log.info("connecting the %s cell", self.ctx.cell.name)
        self.ctx.call("connect the cell", self.ctx.cell.connect)

    def start(self):
        ctx = self.ctx
        cfg = ctx.cfg

        def work(job):
            report: dict = {"cell": ctx.cell.describe(), "warnings": [], "checks": []}
            job.report("devices")
            if not ctx.cell.connected:
                raise DeviceError(f"the {ctx.cell.name} cell is not connected (arm, gripper and camera must be)")
            report["checks"].append("arm, gripper and camera connected")
            q = np.asarray(ctx.cell.arm.joint_positions(), dtype=np.float64)
            lo, hi = np.asarray(cfg.robot.joint_lower), np.asarray(cfg.robot.joint_upper)
            if q.shape != (6,) or not np.all(np.isfinite(q)) or np.any(q < lo) or np.any(q > hi):
                raise DeviceError(f"joint readings {np.round(q, 3).tolist()} rad are not within the limits "
                                  f"[{lo.tolist()}, {hi.tolist()}]")
            report["checks"].append(f"joint readings within limits: {np.round(q, 3).tolist()} rad")
            job.report("backends")
            dcfg = cfg.perception.discovery
            if dcfg.backend == "openai":
                why = probe_endpoint(dcfg.openai.base_url)
                if why:
                    report["warnings"].append(f"VLM endpoint: {why}; discovery will fall back")
                else:
                    report["checks"].append(f"VLM endpoint answers at {dcfg.openai.base_url}")
            seg = cfg.perception.segmenter
            if seg.backend == "sam3":
                from roboseg.perception.sam3 import resolve_checkpoint

                resolve_checkpoint(seg.sam3.checkpoint)  # raises ModelLoadError naming where it looked
                report["checks"].append(f"SAM3 checkpoint found ({seg.sam3.checkpoint})")
            if cfg.grasp.proposer == "anygrasp":
                sdk = cfg.grasp.anygrasp
                if not (sdk.sdk_dir and sdk.checkpoint_path):
                    report["warnings"].append("AnyGrasp: grasp.anygrasp.sdk_dir / checkpoint_path not set; "
                                              f"proposals will fall back to {cfg.run.proposer_fallback}")
            if not ctx.cell.simulated and cfg.motion.safety.dry_run:
                report["warnings"].append("DRY RUN: motions are planned and recorded, the robot does not move")
            return report
        return work

    def finish(self, report) -> Status:
        self.set(keys.PREFLIGHT, report)
        for w in report["warnings"]:
            log.warning("preflight: %s", w)
        msg = f"{len(report['checks'])} checks passed"
        if report["warnings"]:
            msg += f"; warnings: {'; '.join(report['warnings'])}"
        return self.succeed(msg)
