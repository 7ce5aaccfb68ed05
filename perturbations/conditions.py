"""The paper's evaluation conditions (Sec. 4.1, A.4): levels 1-3 progressively add the shifts."""
from robustbench_sf.conditions import Condition

CONDITIONS = {c.name: c for c in [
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
