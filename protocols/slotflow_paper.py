"""The SlotFlow paper's protocol (Sec. 4.1, A.4; Tables 1-4), registered through the
``sfbench.protocols`` entry point like any plugin's: its eight conditions, its tables with their
rows, the per-policy settings of its profiles, the comparisons its report makes and its latency
baseline. Nothing in the core names any of it."""
from dataclasses import replace

from robustbench_sf.protocol.conditions import Condition
from robustbench_sf.protocol.definition import Protocol
from robustbench_sf.protocol.table_layouts import TableLayout

CONDITIONS = {c.name: c for c in [  # levels 1-3 progressively add the shifts
    Condition("level0", "in-distribution: nominal placement with training jitter", ()),
    Condition("level1", "background replacement", (("background", {}),)),
    Condition("level2", "background + illumination", (("background", {}), ("lighting", {}))),
    Condition("level3", "background + illumination + initial joints",
              (("background", {}), ("lighting", {}), ("init_joints", {}))),
    Condition("pos", "target translated uniformly within +-0.15 m per table axis",
              (("translation", {"max_offset": 0.15}),)),
    Condition("displace_5cm", "target moved 5 cm before the first contact (history full)",
              (("displacement", {"distance": 0.05}),)),
    Condition("displace_10cm", "target moved 10 cm before the first contact (history full)",
              (("displacement", {"distance": 0.10}),)),
    Condition("displace_15cm", "target moved 15 cm before the first contact (history full)",
              (("displacement", {"distance": 0.15}),)),
]}

#: Conditions sfbench adds to take the paper's apart (not columns of its tables): ``joints`` is level
#: 3's initial-joint shift without its visual ones, what the joint-spread variant's demos are recorded
#: under (docs/results/floor_causes.md).
PARTS = {c.name: c for c in [
    Condition("joints", "initial joints only (init_joints, std 0.1 rad): level 3 without the visual shift",
              (("init_joints", {}),)),
]}

_MAIN = (("level0", "Level 0"), ("level1", "Level 1"), ("level2", "Level 2"), ("level3", "Level 3"),
         ("pos", "Pos Pert."))

TABLES = {
    "main": TableLayout(_MAIN, description="success under the visual and positional shifts (Table 1)"),
    "displacement": TableLayout((("displace_5cm", "5 cm"), ("displace_10cm", "10 cm"), ("displace_15cm", "15 cm")),
                                description="target moved mid-rollout (Table 2)"),
    "ablation": TableLayout(_MAIN, rows=("a2a", "slotflow_semantic_only", "slotflow", "a2a_effnet", "slotflow_effnet"),
                            traits=(("backbone", "Backbone"), ("semantic", "Semantic"), ("spatial", "Spatial")),
                            baseline="slotflow", description="SlotFlow's components (Table 3)"),
    "controlled": TableLayout(_MAIN[1:], rows=("a2a", "slotflow_gaussian_init", "a2a_mask_pooled",
                                               "slotflow_spatial_only", "slotflow_no_crop", "slotflow"),
                              baseline="slotflow", description="controlled comparison (Table 4)"),
    "latency": TableLayout(measure="latency", baseline="a2a", description="act() time per policy, x A2A"),
}

_SLOTFLOW = ("slotflow", "slotflow_effnet", "slotflow_gaussian_init", "slotflow_no_crop", "slotflow_semantic_only",
             "slotflow_spatial_only", "a2a_mask_pooled")
_A2A = ("a2a", "a2a_blind", "a2a_effnet", "vita")
_DIT = ("fm_dit", "fm_dit_blind", "ddpm_dit")


def _overrides() -> dict:
    """profile -> policy -> config fields. test: every network narrow enough for CI. quick sets
    SlotFlow's ``anchor_gain`` to 100: the zero-initialised anchor scale moves about lr per Adam
    step, so in quick's ~1.5k steps at gain 1 it stays near 0 (measured: |scale| 0.01-0.02, a
    semantic-only policy in effect); at gain 100 it reached an effective 0.24 and SlotFlow then
    beat A2A under ``pos`` by 20 points on the +-8 cm demos (close_box study). paper: 224 px CFM
    input and a ResNet18 backbone."""
    narrow = {"feat_dim": 16, "cond_dim": 64}
    slot = {**narrow, "latent_dim": 64, "slot_dim": 32, "cfm_width": 32, "decoder_hidden": 16}
    test = {**{p: {**narrow, "latent_dim": 64} for p in _A2A},
            **{p: {**narrow, "dit_dim": 32, "dit_depth": 2} for p in _DIT},
            "score_unet": {**narrow, "unet_dims": (32, 64)},
            **{p: dict(slot) for p in _SLOTFLOW}}
    quick = {p: {"cfm_input": 64, "anchor_gain": 100.0} for p in _SLOTFLOW}
    paper = {p: {"cfm_input": 224, "backbone": "resnet18"} for p in _SLOTFLOW}
    return {"test": test, "quick": quick, "paper": paper}


PROTOCOL = Protocol(
    name="slotflow_paper",
    description="the SlotFlow paper: three tasks x eight conditions, six methods and a blind control",
    default_condition="level0",
    default_task="close_box",
    expert="expert",
    level_name="level{n}",
    conditions=tuple(CONDITIONS),
    policies=("a2a", "a2a_blind", "ddpm_dit", "fm_dit", "score_unet", "slotflow", "vita"),
    tables=TABLES,
    report=(("main", "Main table"), ("displacement", "Mid-rollout displacement")),
    comparisons=(("slotflow", "a2a"), ("a2a", "a2a_blind")),
    summary=("a2a", "a2a_blind"),
    latency_baseline="a2a",
    overrides=_overrides(),
    # pick_cube: 50 demos starve every method (A2A 83 -> 98 %, VITA 23 -> 98 %, FM-DiT 8 -> 37 % with
    # 100, docs/results/pick_cube_sighted_ceiling.md)
    task_demos={"quick": {"pick_cube": 100}},
)

def _demos_under(condition: str, name: str, description: str) -> Protocol:
    """The paper's protocol (conditions, methods, budgets, overrides) with every task's demos, at
    every profile, recorded under ``condition``: a declared variant, its checkpoints and store its own."""
    tasks = ("close_box", "pick_cube", "push_cube")
    return replace(PROTOCOL, name=name, variant_of=PROTOCOL.name, description=description,
                   demo_conditions={profile: dict.fromkeys(tasks, condition) for profile in ("test", "quick", "paper")})


#: The rule the level-3 floor's measured cause supports (docs/results/floor_causes.md: a policy trained
#: on home-pose starts has never seen where init_joints puts the arm; Score U-Net on push_cube kept 83 %
#: under it with joint-spread demos against 13 % with the paper's), declared before any re-run.
JOINT_SPREAD = _demos_under("joints", "slotflow_paper_joint_spread",
                            "the SlotFlow paper's protocol, its demos recorded with the arm started 0.1 rad per "
                            "joint from home (level 3's init_joints) instead of at home")

#: The rule the displacement floor's measured cause supports (docs/results/floor_causes.md: no demo
#: shows a target that moves; trained on demos recorded under displace_10cm, where the expert
#: re-targets, Score U-Net on push_cube succeeded there 77 % against 3 %), declared before any re-run.
#: Its 10 cm column then tests a shift its demos show, its 5 and 15 cm columns distances they do not.
RECOVERY = _demos_under("displace_10cm", "slotflow_paper_recovery",
                        "the SlotFlow paper's protocol, its demos recorded with the target moved 10 cm "
                        "mid-approach (displace_10cm: the expert re-targets) instead of never")
