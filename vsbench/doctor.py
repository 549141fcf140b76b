"""`vsbench doctor`: what works on this machine, checked for real rather than assumed."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass

from vsbench import allocator, hardware

# Renders one lit box; run in a child process because a broken GL driver can crash Python.
RENDER_PROBE = """
import mujoco
xml = '<mujoco><worldbody><light pos="0 0 2"/><geom type="box" size=".1 .1 .1" rgba="1 0 0 1"/>'
xml += '<camera name="c" pos="0 0 1"/></worldbody></mujoco>'
model = mujoco.MjModel.from_xml_string(xml)
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
renderer = mujoco.Renderer(model, 32, 32)
renderer.update_scene(data, camera="c")
image = renderer.render()
renderer.close()
print(image.shape, int(image[..., 0].max()))
"""

ROBOSUITE_PROBE = """
import mujoco, robosuite
print(robosuite.__version__, mujoco.__version__)
"""

# cv2's version and the GUI backend it was built with ("NONE" for opencv-python-headless).
OPENCV_PROBE = """
import cv2
gui = [line.split(":", 1)[1].strip() for line in cv2.getBuildInformation().splitlines()
       if line.strip().startswith("GUI:")]
print(cv2.__version__, gui[0] if gui else "unknown")
"""
# robosuite depends on opencv-python (the Qt build) and vsbench on opencv-python-headless; both
# install into the one cv2 package, and whichever pip installs last provides it.
# robosuite requires opencv-python (the GUI build); vsbench requires the headless one, and both
# install into one cv2 folder. Reinstalling the headless build last leaves its files in place
# and both requirements met.
OPENCV_FIX = "pip install --force-reinstall --no-deps opencv-python-headless"


@dataclass
class Check:
    name: str
    status: str  # "ok", "warn" or "fail"
    detail: str


def _probe(code: str, timeout: float, env: dict[str, str] | None = None) -> tuple[bool, str]:
    try:
        done = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
        )
    except subprocess.TimeoutExpired:
        return False, f"no answer within {timeout:.0f} s"
    if done.returncode != 0:
        lines = [line for line in done.stderr.strip().splitlines() if line.strip()]
        return False, lines[-1] if lines else f"exit code {done.returncode}"
    return True, done.stdout.strip().splitlines()[-1]


def check_torch() -> list[Check]:
    import torch

    devices = ["cpu"]
    if torch.cuda.is_available():
        devices += [
            f"cuda:{i} {torch.cuda.get_device_name(i)}" for i in range(torch.cuda.device_count())
        ]
    bf16 = (
        "bf16 fast path (AMX/AVX-512 BF16)"
        if hardware.cpu_has_fast_bf16()
        else "no bf16 fast path: fp32"
    )
    return [
        Check("torch", "ok", f"{torch.__version__}, {torch.get_num_threads()} threads, {bf16}"),
        Check("devices", "ok", ", ".join(devices)),
    ]


def check_rendering() -> Check:
    backend = os.environ.get("MUJOCO_GL", "")
    env = dict(os.environ)
    if not backend:
        # Offscreen rendering needs a headless backend; egl is the one that works without X.
        env["MUJOCO_GL"] = backend = "egl"
    ok, detail = _probe(RENDER_PROBE, timeout=120, env=env)
    if ok:
        return Check("rendering", "ok", f"MUJOCO_GL={backend}: rendered one frame {detail}")
    hint = " (try MUJOCO_GL=egl, or MUJOCO_GL=osmesa with Debian's libosmesa6)"
    return Check("rendering", "fail", f"MUJOCO_GL={backend}: {detail}{hint}")


def check_robosuite() -> Check:
    ok, detail = _probe(ROBOSUITE_PROBE, timeout=120)
    if not ok:
        return Check("robosuite", "warn", f"does not import: {detail}")
    robosuite_version, mujoco_version = detail.split()
    if int(mujoco_version.split(".")[0]) >= 4:
        return Check(
            "robosuite",
            "fail",
            f"robosuite {robosuite_version} with mujoco {mujoco_version}: needs mujoco<4",
        )
    return Check("robosuite", "ok", f"robosuite {robosuite_version} with mujoco {mujoco_version}")


def _installed(distribution: str) -> bool:
    from importlib import metadata

    try:
        metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return False
    return True


def check_opencv() -> Check:
    """Whether cv2 imports (robosuite imports it) and is the headless build, which needs no X
    or GL libraries of the system; the fix command where it is not."""
    ok, detail = _probe(OPENCV_PROBE, timeout=60)
    if not ok:
        return Check("opencv", "fail", f"cv2 does not import: {detail}; fix: {OPENCV_FIX}")
    version, gui = detail.split(maxsplit=1)
    if gui.upper() != "NONE":
        return Check(
            "opencv",
            "warn",
            f"cv2 {version} is the {gui} GUI build (opencv-python), which needs the system's X "
            f"and GL libraries; for the headless build: {OPENCV_FIX}",
        )
    if _installed("opencv-python"):
        return Check(
            "opencv",
            "ok",
            f"cv2 {version} headless (over robosuite's opencv-python: after reinstalling that, "
            f"run {OPENCV_FIX})",
        )
    return Check("opencv", "ok", f"cv2 {version} headless")


def check_weights() -> list[Check]:
    """One ok check per backbone with cached weights; one warning naming the backbones
    without, with the command that fetches them."""
    from vsbench import plugins
    from vsbench.models.backbone import parse_weights_source

    checks = []
    fetchable: list[str] = []
    unfetchable: list[str] = []
    for entry in plugins.registries()["backbone"].entries():
        path = entry.obj.find_local_weights()
        if path is not None:
            checks.append(Check(f"weights {entry.name}", "ok", str(path)))
        elif parse_weights_source(entry.obj.weights_source) is not None:
            fetchable.append(entry.name)
        else:
            unfetchable.append(entry.name)
    if fetchable:
        detail = (
            f"no local ImageNet weights for {', '.join(fetchable)} (pretrained=True will fail); "
            f"fetch them with: vsbench weights fetch {' '.join(fetchable)}"
        )
        checks.append(Check("weights", "warn", detail))
    if unfetchable:
        detail = (
            f"no local weights for {', '.join(unfetchable)} and no source to fetch them from "
            "(pretrained=True will fail); pass a weights file (--pretrained PATH)"
        )
        checks.append(Check("weights (no source)", "warn", detail))
    return checks


def check_plugins() -> Check:
    """Whether every plugin loads and registers; a plugin's mistake is this check's failure,
    not the end of the others."""
    from vsbench import plugins
    from vsbench.errors import VsbenchError

    try:
        found = plugins.registries()
    except VsbenchError as exc:
        return Check("plugins", "fail", str(exc))
    names = sorted(found.plugins)
    return Check("plugins", "ok", f"{len(names)} loaded: {', '.join(names)}")


def check_allocator() -> Check:
    return Check("malloc", "ok", allocator.describe(os.environ, allocator.runs_on_glibc()))


def run_checks() -> list[Check]:
    """Every check, in the order they are printed."""
    plugins = check_plugins()
    return [
        *check_torch(),
        check_rendering(),
        check_robosuite(),
        check_opencv(),
        check_allocator(),
        plugins,
        *(check_weights() if plugins.status == "ok" else []),
    ]
