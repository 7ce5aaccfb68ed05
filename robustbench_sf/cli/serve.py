"""`sfbench serve` (a policy behind the policy server protocol), `export` and `replay` (demos out,
re-rendered), `gallery` (failures)."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from robustbench_sf.api import kind_of
from robustbench_sf.cli.app import app, console, results_option, task_option, user_errors
from robustbench_sf.errors import SfbenchError


@app.command()
@user_errors
def serve(
    policy: str = typer.Option(..., help="Policy to serve (registry name or pkg.mod:Class)."),
    checkpoint: Optional[Path] = typer.Option(None, help="Its checkpoint (trainable policies)."),
    host: str = typer.Option("127.0.0.1", help="Interface to listen on (0.0.0.0: every one)."),
    port: int = typer.Option(5555, help="TCP port (0: any free one; the address is printed)."),
    device: str = typer.Option("cpu", help="cpu or cuda."),
    max_batch: int = typer.Option(16, help="Concurrent act requests answered by one batched forward pass "
                                  "(policies that batch; 1: one request at a time)."),
    wire: str = typer.Option("sfbench", help="sfbench (its own protocol: `run --policy remote`), openpi "
                             "(openpi's websocket policy server protocol: openpi clients, `run --policy openpi`) "
                             "or vla-eval (vla-eval's model-server protocol: `vla-eval run`, "
                             "`run --policy vla-eval`)."),
) -> None:
    """Serve a policy so `sfbench run --policy remote --address HOST:PORT` can evaluate it from
    another process or machine. Prints `serving NAME (CHECKPOINT) on HOST:PORT`, then serves until
    interrupted."""
    from robustbench_sf.registry import POLICIES
    from robustbench_sf.run.remote import PolicyServer
    from robustbench_sf.run.wire import check_max_batch
    from robustbench_sf.train.checkpoint import file_hash, load_policy

    cls = POLICIES.get(policy, allow_import=True)
    if kind_of(cls).remote:
        raise SfbenchError("cannot serve the remote adapter itself")
    if kind_of(cls).privileged:
        raise SfbenchError(f"policy '{policy}' reads the simulator (privileged): it cannot be served")
    if checkpoint is not None and not checkpoint.is_file():
        raise SfbenchError(f"no checkpoint at {checkpoint}")
    if kind_of(cls).trainable:
        if checkpoint is None:
            raise SfbenchError(f"policy '{policy}' needs --checkpoint")
        instance = load_policy(checkpoint, expect=cls.name, device=device)
    elif checkpoint is not None:
        instance = cls.from_checkpoint(str(checkpoint))
    else:
        instance = cls()
    check_max_batch(max_batch)
    if wire not in ("sfbench", "openpi", "vla-eval"):
        raise SfbenchError(f"--wire must be sfbench, openpi or vla-eval, got {wire!r}")
    if wire == "vla-eval":
        try:
            from robustbench_sf.run.vla_eval_server import serve_vla_eval
        except ImportError:
            raise SfbenchError("--wire vla-eval needs vla-eval: pip install vla-eval") from None
        ckpt = file_hash(checkpoint) if checkpoint else "none"

        def ready(address: str) -> None:
            console.print(f"serving {instance.name} ({ckpt}) on {address} (vla-eval wire)", markup=False,
                          highlight=False)
        try:
            serve_vla_eval(instance, host, port, ckpt, on_ready=ready, max_batch=max_batch)
        except OSError as exc:
            raise SfbenchError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
        except KeyboardInterrupt:
            raise typer.Exit(130) from None
        return
    if wire == "openpi":
        try:
            from robustbench_sf.run.openpi_wire import OpenpiServer
            server = OpenpiServer(instance, host, port, checkpoint=file_hash(checkpoint) if checkpoint else "none",
                                  max_batch=max_batch)
        except ImportError:
            raise SfbenchError("--wire openpi needs the websockets package: pip install 'sfbench[openpi]'") from None
        except OSError as exc:
            raise SfbenchError(f"cannot serve on {host}:{port}: {exc.strerror or exc}") from None
        console.print(f"serving {instance.name} ({server.meta['checkpoint']}) on {server.address} (openpi wire)",
                      markup=False, highlight=False)
        _serve_until_interrupted(server)
        return
    server = PolicyServer(instance, host, port, checkpoint=file_hash(checkpoint) if checkpoint else "none",
                          max_batch=max_batch)
    console.print(f"serving {instance.name} ({server.meta['checkpoint']}) on {server.address}", markup=False,
                  highlight=False)
    _serve_until_interrupted(server)


def _serve_until_interrupted(server) -> None:
    """Serve until Ctrl-C, then exit 130 (the shell's code for an interrupt), with no traceback."""
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        raise typer.Exit(130) from None


@app.command()
@user_errors
def export(
    data: Path = typer.Option(..., help="A demo dataset directory (sfbench demos)."),
    out: Path = typer.Option(..., help="The file (robomimic) or directory (lerobot) to write, a new one."),
    fmt: str = typer.Option("robomimic", "--format", help="robomimic (hdf5) or lerobot (v3.0 directory)."),
) -> None:
    """Write a demo dataset in another tool's format: robomimic hdf5 (data/demo_i/{obs, actions,
    states, rewards, dones}, env metadata, a train/valid mask) or a LeRobot v3.0 dataset (parquet
    frames, one mp4 per episode, meta/info.json, tasks, episodes, stats)."""
    from robustbench_sf.train.export import export as run_export
    from robustbench_sf.util.inputs import output_dir, output_file

    (output_dir if fmt == "lerobot" else output_file)(out, "--out")  # before any file is read
    console.print(f"wrote [bold]{run_export(data, out, fmt)}[/bold]")


@app.command()
@user_errors
def replay(
    data: Path = typer.Option(..., help="A demo dataset directory (sfbench demos) with simulator states."),
    out: Optional[Path] = typer.Option(None, help="Write the re-rendered demos as a new dataset here."),
    condition: Optional[str] = typer.Option(None, "--condition", "-c", help="A visual condition to render under "
                                            "[default: the protocol's default condition]."),
    image_size: Optional[int] = typer.Option(None, help="Camera side in pixels [default: the dataset's]."),
    episode: List[int] = typer.Option([], "--episode", help="Episode index (repeatable) [default: all]."),
    video: Optional[Path] = typer.Option(None, help="Also write the first replayed episode as .mp4/.gif."),
    conditions_file: Optional[Path] = typer.Option(None, help="TOML file with more conditions."),
) -> None:
    """Re-render recorded demos from their simulator states: under another (visual) condition or at
    another resolution, without rerunning the expert; states and actions are kept."""
    from robustbench_sf.protocol.definition import current
    from robustbench_sf.train.replay import replay_dataset

    condition = condition or current().default_condition
    done = replay_dataset(data, out, condition, image_size, episode or None, video,
                          str(conditions_file) if conditions_file else None)
    console.print(f"replayed {done['episodes']} episodes ({done['steps']} steps) under {condition}"
                  + (f"; dataset [bold]{done['out']}[/bold]" if done["out"] else "")
                  + (f"; video [bold]{done['video']}[/bold]" if done["video"] else ""))


@app.command()
@user_errors
def gallery(
    task: str = task_option("Task name."),
    results: Path = results_option("Results store (videos are in its ../videos)."),
) -> None:
    """The failure gallery of a task's recorded episodes (`run --record N`): gallery.html (every
    failure video with its reason, by condition) and gallery.png (their last frames)."""
    from robustbench_sf.analysis.gallery import build_gallery

    page, sheet = build_gallery(results, task)
    console.print(f"wrote [bold]{page}[/bold] and [bold]{sheet}[/bold]")
