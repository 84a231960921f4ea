"""ParaView output of a short coupled run, and a picture rendered from the written ``.vtu`` file.

Runs the demo truck for a few hundredths of a second on the ``small`` preset
with ``output.vtk = true`` (three snapshot times), so the output folder holds
``fields_<step>.vtu`` files and the time collection ``fields.pvd`` that
ParaView opens as one series. Then it reads the last ``.vtu`` back with
meshio and draws the vertical strain ``e_zz`` on the longitudinal section
under the right rear outer tyre (``y = -1.095 m``): ``docs/vtk_ezz_section.png``.

    python examples/paraview_fields.py [--out paraview-demo] [--png docs/vtk_ezz_section.png]

About a minute on one core (static start, 0.03 s of explicit dynamics on
25 200 elements).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def run(out: str | Path = "paraview-demo", png: str | Path | None = None, duration: float = 0.03) -> dict:
    """Run, render and return ``{"pvd": path, "vtu": [paths], "png": path or None}``."""
    from cosim.config import load_builtin, override
    from cosim.jobs import run_scenario
    from cosim.vtk import render_section

    times = [round(duration * f, 6) for f in (1 / 3, 2 / 3, 1.0)]
    scn = override(load_builtin("demo"), {
        "pavement.mesh.preset": "small", "run.x_start": 7.0, "run.duration": duration, "probes": [],
        "output.snapshot_times": times, "output.snapshot_planes": ["surface"], "output.vtk": True,
        "solver.energy_every": 0})
    run_scenario(scn, out, progress=False)
    out = Path(out)
    vtus = sorted(out.glob("fields_*.vtu"))
    result = {"pvd": out / "fields.pvd", "vtu": vtus, "png": None}
    if png is not None:
        Path(png).parent.mkdir(parents=True, exist_ok=True)
        result["png"] = render_section(vtus[-1], png, y=-1.095, array="strain", component="zz", depth=1.0)
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="paraview-demo", help="output folder of the run")
    ap.add_argument("--png", default="docs/vtk_ezz_section.png", help="picture rendered from the last .vtu")
    args = ap.parse_args(argv)
    r = run(args.out, args.png)
    print(f"{r['pvd']} ({len(r['vtu'])} files); picture {r['png']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
