"""Build the installable Blender extension zip (``make blender-extension``).

Blender's own ``blender --command extension build`` needs the Blender binary,
which the PyPI ``bpy`` module does not have (``bpy.app.binary_path`` is empty),
so this script follows the manifest rules of Blender's extension docs itself:
the add-on's modules and ``blender_manifest.toml`` at the zip root, wheels under
``./wheels/`` listed in the manifest with forward slashes, one set per platform,
and never numpy (Blender ships its own; a bundled numpy breaks other add-ons).

    python blender_addon/build_extension.py --out dist [--platforms linux-x64,windows-x64,...]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
MODULES = ("__init__.py", "operators.py", "panels.py", "properties.py", "bridge.py", "transfer.py")

#: Blender platform name -> pip --platform tags
PLATFORMS = {
    "linux-x64": ["manylinux_2_17_x86_64", "manylinux2014_x86_64", "manylinux_2_28_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_12_0_arm64", "macosx_14_0_arm64"],
    "macos-x64": ["macosx_10_14_x86_64", "macosx_10_15_x86_64"],
}
#: runtime wheels besides ours (numpy deliberately absent)
DEPENDENCIES = ["scipy>=1.13,<1.18", "numba>=0.60,<0.70", "llvmlite>=0.43,<0.52"]


def _pip(*args):
    subprocess.run([sys.executable, "-m", "pip", "--disable-pip-version-check", "-q", *args], check=True)


def build(out: Path, platforms: list[str]) -> Path:
    bad = [p for p in platforms if p not in PLATFORMS]
    if bad:
        raise SystemExit(f"build_extension: unknown platform(s) {bad}; known: {sorted(PLATFORMS)}")
    manifest = (HERE / "blender_manifest.toml").read_text()
    version = re.search(r'^version\s*=\s*"([^"]+)"', manifest, re.M).group(1)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        wheels = Path(tmp) / "wheels"
        wheels.mkdir()
        _pip("wheel", "--no-deps", "-w", str(wheels), str(ROOT))
        for plat in platforms:
            tags = [a for t in PLATFORMS[plat] for a in ("--platform", t)]
            _pip("download", "--no-deps", "--only-binary=:all:", "--python-version", "3.11",
                 "--implementation", "cp", "--abi", "cp311", *tags, "-d", str(wheels), *DEPENDENCIES)
        names = sorted(p.name for p in wheels.glob("*.whl"))
        if any(n.startswith("numpy-") for n in names):
            raise SystemExit("build_extension: numpy must never be bundled")
        wl = ",\n  ".join(f'"./wheels/{n}"' for n in names)
        manifest = re.sub(r"^wheels\s*=.*$", f"wheels = [\n  {wl},\n]", manifest, flags=re.M)
        pl = ", ".join(f'"{p}"' for p in platforms)
        manifest = re.sub(r"^platforms\s*=.*$", f"platforms = [{pl}]", manifest, flags=re.M)
        zpath = out / f"metriccoarsen-{version}.zip"
        tmpzip = zpath.with_suffix(".zip.part")
        with zipfile.ZipFile(tmpzip, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("blender_manifest.toml", manifest)
            for m in MODULES:
                z.write(HERE / m, m)
            for n in names:
                z.write(wheels / n, f"wheels/{n}")
        tmpzip.replace(zpath)
    return zpath


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "dist"))
    ap.add_argument("--platforms", default="linux-x64", help="comma-separated: " + ",".join(PLATFORMS))
    a = ap.parse_args(argv)
    z = build(Path(a.out), [p for p in a.platforms.split(",") if p])
    print(z)


if __name__ == "__main__":
    main()
