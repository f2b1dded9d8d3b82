"""Build the vendored JSS (an independent SCAMP-5 SDK simulator) out of tree and run programs on it.

Test-time oracle only: nothing in the package imports this. The build follows
REFERENCE.md "JSS": Debian's librttr-dev, nlohmann-json3-dev and libopencv-dev replace conan,
the uWebSockets UI is replaced by a no-op header (``jss_support/ui_stub``), the statistics
packer (which does not compile without TRACK_STATISTICS) is left out, and a small driver
(``jss_support/jss_dump.cpp``) runs one program once and dumps every register. Nothing is
written into the vendored tree: sources are compiled from where they are into a cache folder
(``$FOCALNAV_JSS_CACHE`` or ``~/.cache/focalnav/jss-35d5669``).

Run it by hand with ``python tests/ppa/sdk/jss_build.py`` to build (a few minutes on 2 cores).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

JSS_COMMIT = "35d5669"
HERE = Path(__file__).resolve().parent
SUPPORT = HERE / "jss_support"
DEFAULT_VENDOR = Path(__file__).resolve().parents[4] / "shared" / "vendor" / "jss"
VENDOR = Path(os.environ.get("FOCALNAV_JSS_SOURCE", DEFAULT_VENDOR))
CACHE = Path(os.environ.get("FOCALNAV_JSS_CACHE", Path.home() / ".cache" / "focalnav" / f"jss-{JSS_COMMIT}"))
ANALOG = ("PIX", "NEWS", "A", "B", "C", "D", "E", "F")
DIGITAL = ("FLAG", *(f"R{i}" for i in range(13)))
_LEFT_OUT = ("src/simulator/ui/", "src/simulator/metrics/packer.cpp", "scamp5/analognet2/")

_CMAKE = """cmake_minimum_required(VERSION 3.15)
project(jss_dump CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_BUILD_TYPE Release)
find_package(OpenCV REQUIRED)
find_package(rttr CONFIG REQUIRED PATHS /usr/share/rttr/cmake)
find_package(nlohmann_json REQUIRED)
add_executable(jss_dump {sources})
target_include_directories(jss_dump BEFORE PRIVATE "{stub}")
target_include_directories(jss_dump PRIVATE "{vendor}/include" "{vendor}" ${{OpenCV_INCLUDE_DIRS}})
target_compile_options(jss_dump PRIVATE -O2 -w)
target_link_libraries(jss_dump PRIVATE ${{OpenCV_LIBS}} RTTR::Core nlohmann_json::nlohmann_json)
"""


def missing_build_deps() -> str | None:
    """Why JSS cannot be built here (None when it can)."""
    if not (VENDOR / "scamp5" / "scamp5.cpp").is_file():
        return f"JSS sources not found at {VENDOR}"
    for tool in ("cmake", "g++"):
        if shutil.which(tool) is None:
            return f"{tool} is not installed (.ci/run installs JSS's build dependencies)"
    for header, package in (("/usr/include/rttr/type", "librttr-dev"),
                            ("/usr/include/nlohmann/json.hpp", "nlohmann-json3-dev"),
                            ("/usr/include/opencv4/opencv2/opencv.hpp", "libopencv-dev")):
        if not Path(header).exists():
            return f"{package} is not installed (.ci/run installs JSS's build dependencies)"
    return None


def _sources() -> list[Path]:
    found = [*sorted((VENDOR / "src").rglob("*.cpp")), VENDOR / "scamp5" / "scamp5.cpp"]
    keep = [p for p in found if not any(str(p.relative_to(VENDOR)).startswith(x) for x in _LEFT_OUT)]
    return [*keep, SUPPORT / "jss_dump.cpp"]


def build(*, jobs: int = 2) -> Path:
    """Build the driver if it is not built yet; returns the executable's path."""
    exe = CACHE / "build" / "jss_dump"
    if exe.is_file():
        return exe
    reason = missing_build_deps()
    if reason:
        raise RuntimeError(reason)
    CACHE.mkdir(parents=True, exist_ok=True)
    sources = " ".join(f'"{p}"' for p in _sources())
    (CACHE / "CMakeLists.txt").write_text(_CMAKE.format(sources=sources, stub=SUPPORT / "ui_stub", vendor=VENDOR))
    log = CACHE / "build.log"
    with log.open("w") as out:
        for cmd in (["cmake", "-S", str(CACHE), "-B", str(CACHE / "build")],
                    ["cmake", "--build", str(CACHE / "build"), "-j", str(jobs)]):
            if subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT).returncode:
                raise RuntimeError(f"JSS build failed ({' '.join(cmd)}); see {log}")
    return exe


def config(image_png: Path, rows: int, cols: int) -> dict:
    """A JSS config reading ``image_png`` (which must already be rows x cols: JSS crops larger
    images oddly) as the pixel input, no UI, one frame."""
    return {
        "architecture": "SCAMP5", "frames": 1, "frame_time": False, "with_stats": False,
        "ui_enabled": False,
        "SCAMP5": {
            "rows": rows, "cols": cols, "row_stride": 1, "col_stride": 1, "origin": "TOP_RIGHT",
            "config": {"process_node": 180, "clock_rate": 1e7},
            "components": [{
                "_inherit": ["config", "rows", "cols", "row_stride", "col_stride"],
                "_component": "ProcessingElement", "_name": "pe",
                "analogue_registers": [*list(ANALOG[:2]), "IN", *list(ANALOG[2:])],
                "digital_registers": ["FLAG", "SELECT", "RECT", *(f"R{i}" for i in range(12)),
                                      {"name": "R12", "mask": "R0"}],
                "pixel": {"camera_index": 0, "path": str(image_png), "input_source": "IMAGE"},
            }],
        },
    }


def run_program(exe: Path, program: Path, image: np.ndarray, workdir: Path) -> dict[str, np.ndarray]:
    """Run ``program`` on JSS with ``image`` (uint8 (H, W)) as the scene; every register, int16
    for analog, bool for digital."""
    import cv2

    workdir.mkdir(parents=True, exist_ok=True)
    png = workdir / "scene.png"
    cv2.imwrite(str(png), image)
    cfg = workdir / "config.json"
    cfg.write_text(json.dumps(config(png, *image.shape)))
    proc = subprocess.run([str(exe), str(cfg), str(program), str(workdir)], capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f"JSS failed on {program.name}: {proc.stderr.strip() or proc.stdout.strip()}")
    out = {}
    for line in (workdir / "manifest.txt").read_text().splitlines():
        name, kind, rows, cols, _size = line.split()
        dtype = np.int16 if kind == "a" else np.uint8
        raw = np.fromfile(workdir / f"{name}.raw", dtype=dtype).reshape(int(rows), int(cols))
        out[name] = raw if kind == "a" else raw != 0
    return out


if __name__ == "__main__":
    print(build())
    sys.exit(0)
