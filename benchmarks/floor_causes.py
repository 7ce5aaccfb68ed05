"""Why are level 3 and the displacement columns at the floor? Measured on the scripted expert and
the scenes, no trained policy needed (a policy's own sweep comes from `sfbench sweep`).

Per task, printed as Markdown:

1. What the demos cover at the start: the arm's initial joint spread over level-0 resets (the
   demos start there) against the init_joints dose (std 0.1 rad per joint), and how far that dose
   moves the gripper at reset (cm, median and 90th percentile).
2. Where the displacement trigger falls in the expert's own motion: the expert's phase at the
   task's ``displace_step`` (pick: 0 hover, 1 descend, 2 close, 3 lift; push: 0 line up, 1 drop
   behind, 2 push, 3 lift off), the trigger as a fraction of the expert's episode, and the step of
   the expert's first contact with the target.
3. The expert's success against the init_joints std and the displacement distance (it is
   closed-loop and privileged, so this says the condition is solvable, not that a policy will).

    python benchmarks/floor_causes.py --episodes 20 [--tasks close_box,pick_cube,push_cube]
"""
from __future__ import annotations

import argparse
import statistics

import numpy as np

import robustbench_sf  # noqa: F401
from robustbench_sf.registry import PERTURBATIONS
from robustbench_sf.rollout.episode import PerturbedEpisode
from robustbench_sf.rollout.seeding import EpisodeStreams
from robustbench_sf.train.demos import expert_episode, make_task

SEED = 42


def touches_target(env) -> bool:
    """Whether a robot or gripper geom touches the task's target object."""
    import mujoco  # after robustbench_sf, which picks the headless GL backend

    model, data, target = env.model, env.data, env.task.target_object
    for i in range(data.ncon):
        c = data.contact[i]
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g]) or "" for g in
                 (c.geom1, c.geom2)]
        if any(n.startswith(target) for n in names) and any(n.startswith(("robot", "gripper")) for n in names):
            return True
    return False


def start_spread(env, task: str, episodes: int, std: float) -> dict:
    """Initial joint std (rad) at level 0 and the gripper's move at reset (cm) under init_joints."""
    level0, moved = [], []
    pert = PERTURBATIONS.get("init_joints")(std=std)
    for i in range(episodes):
        ep = PerturbedEpisode(env, EpisodeStreams(SEED, task, "floor", i), ())
        ep.start()
        level0.append(env.arm_qpos().copy())
        home_eef = np.array(env.observe()["state"][:3])
        ep.end()
        ep = PerturbedEpisode(env, EpisodeStreams(SEED, task, "floor", i), (pert,))
        ep.start()
        moved.append(100 * float(np.linalg.norm(np.array(env.observe()["state"][:3]) - home_eef)))
        ep.end()
    return {"level0_std": float(np.std(np.stack(level0), axis=0).max()), "moved_median": statistics.median(moved),
            "moved_p90": float(np.percentile(moved, 90))}


def expert_timeline(env, task: str, episodes: int) -> dict:
    """The expert's phase at the displacement trigger, its episode length and first target contact."""
    trigger = env.task.config.displace_step
    phases, lengths, contacts = [], [], []
    for i in range(episodes):
        ep = PerturbedEpisode(env, EpisodeStreams(SEED, task, "floor", i), ())
        ep.start()
        expert = env.task.make_expert()
        expert.reset(env)
        contact, done = None, env.config.horizon
        for t in range(env.config.horizon):
            if t == trigger:
                phases.append(getattr(expert, "phase", None))
            env.apply(expert.act(env))
            if contact is None and touches_target(env):
                contact = t + 1
            if env.is_success():
                done = t + 1
                break
        ep.end()
        lengths.append(done)
        contacts.append(contact if contact is not None else env.config.horizon)
    counts = {p: phases.count(p) for p in sorted({p for p in phases if p is not None})}
    return {"trigger": trigger, "phases": counts, "length": statistics.median(lengths),
            "contact": statistics.median(contacts), "before_contact": sum(c > trigger for c in contacts)}


def expert_rate(env, task: str, perturbation: str, episodes: int, **params) -> int:
    pert = PERTURBATIONS.get(perturbation)(**params)
    return sum(expert_episode(env, EpisodeStreams(SEED, task, f"floor-{perturbation}", i), (pert,)).success
               for i in range(episodes))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--tasks", default="close_box,pick_cube,push_cube")
    ap.add_argument("--stds", default="0,0.05,0.1,0.2,0.3")
    ap.add_argument("--distances", default="0,0.05,0.1,0.15")
    args = ap.parse_args()
    n = args.episodes
    stds = [float(s) for s in args.stds.split(",")]
    dists = [float(d) for d in args.distances.split(",")]
    spread, timeline, joints, moves = {}, {}, {}, {}
    tasks = args.tasks.split(",")
    for task in tasks:
        env = make_task(task).make_env()
        spread[task] = start_spread(env, task, n, 0.1)
        timeline[task] = expert_timeline(env, task, n)
        joints[task] = [expert_rate(env, task, "init_joints", n, std=s) for s in stds]
        moves[task] = [expert_rate(env, task, "displacement", n, distance=d) for d in dists]
        env.close()
        print(f"{task}: {spread[task]} {timeline[task]} joints {joints[task]} displacement {moves[task]}", flush=True)
    print(f"\n### What the demos cover at the start ({n} level-0 resets per task)\n")
    print("| task | level-0 initial joint std (rad, max over joints) | init_joints dose (rad) | gripper moved at "
          "reset by it (cm, median / p90) |\n|---|---|---|---|")
    for t in tasks:
        s = spread[t]
        print(f"| {t} | {s['level0_std']:.4f} | 0.1 | {s['moved_median']:.1f} / {s['moved_p90']:.1f} |")
    print(f"\n### Where the displacement trigger falls in the expert's motion ({n} level-0 episodes)\n")
    print("| task | trigger (control step) | expert phase at the trigger (count) | first target contact (median "
          "step) | episodes where the trigger comes before contact | expert episode length (median) |\n"
          "|---|---|---|---|---|---|")
    for t in tasks:
        x = timeline[t]
        print(f"| {t} | {x['trigger']} | {x['phases'] or '-'} | {x['contact']} | {x['before_contact']}/{n} | "
              f"{x['length']} |")
    print(f"\n### The expert against the dose (successes of {n})\n")
    print("| task | " + " | ".join(f"init_joints std {s}" for s in stds) + " | "
          + " | ".join(f"displacement {d} m" for d in dists) + " |\n|---|" + "---|" * (len(stds) + len(dists)))
    for t in tasks:
        print(f"| {t} | " + " | ".join(str(v) for v in joints[t] + moves[t]) + " |")


if __name__ == "__main__":
    main()
