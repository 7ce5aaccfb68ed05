"""The `sfbench` command line: ``app`` (a leaf module, ``cli.app``) and one module per group of
commands, each of which imports only ``cli.app`` and ``cli.args`` from here; importing this package
registers them all, then the commands plugins add (``sfbench.commands``).

    app.py        the typer app, consoles, one-line errors, --protocol
    args.py       option values -> what the core takes
    basics.py     list, demos, expert, preview
    train.py      train, latency
    run.py        run
    reproduce.py  reproduce, plot
    tables.py     table
    analysis.py   probe, report, plan, selftest
    serve.py      serve, export, replay, gallery
    store.py      store compact, store declare
    sweep.py      sweep
"""
# the order `sfbench --help` lists them in
from robustbench_sf.cli import basics, train, run, reproduce, tables, analysis, serve, store, sweep  # noqa: F401, I001
from robustbench_sf.cli.app import EXIT_FAULTS, app, console, main, plugin_commands  # noqa: F401

plugin_commands()
