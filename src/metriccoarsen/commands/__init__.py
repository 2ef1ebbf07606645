"""The CLI sub-commands, one module each (in ``--help`` order):

* :mod:`.info`         ``info MESH [--json]``: counts, zones and quality of a mesh
* :mod:`.coarsen`      ``coarsen INPUT OUTPUT [--levels N] ...``: coarsen a mesh
* :mod:`.metric`       ``metric MESH OUT.vtu``: the point metric, sizes, anisotropy and layers as VTU
* :mod:`.demo`         ``demo [OUTDIR]``: the main job on the built-in default mesh
* :mod:`.compare`      ``compare MESH``: metriccoarsen against the QEM simplifiers
* :mod:`.solve_bench`  ``solve-bench MESH``: multigrid convergence with the hierarchy vs PyAMG

Each module defines ``NAME`` (the sub-command), ``HELP`` (its line in
``metriccoarsen --help``), ``add_arguments(parser)`` (its arguments, on the
sub-parser :mod:`metriccoarsen.cli` made for it) and ``run(args) -> int``
(its behaviour; errors are raised, :func:`metriccoarsen.cli.main` turns them
into exit codes).
"""

#: the command modules, in ``--help`` order
MODULES = ("info", "coarsen", "metric", "demo", "compare", "solve_bench")
