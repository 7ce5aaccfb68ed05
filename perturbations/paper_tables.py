"""The paper's table layouts (Tables 1-4 of the SlotFlow paper) as data, registered through the
``sfbench.tables`` entry point like any plugin's."""
from robustbench_sf.table_layouts import TableLayout

_MAIN = (("level0", "Level 0"), ("level1", "Level 1"), ("level2", "Level 2"), ("level3", "Level 3"),
         ("pos", "Pos Pert."))

TABLES = {
    "main": TableLayout(_MAIN, description="success under the visual and positional shifts (Table 1)"),
    "displacement": TableLayout((("displace_5cm", "5 cm"), ("displace_10cm", "10 cm"), ("displace_15cm", "15 cm")),
                                description="target moved mid-rollout (Table 2)"),
    "ablation": TableLayout(_MAIN, rows="declared",
                            traits=(("backbone", "Backbone"), ("semantic", "Semantic"), ("spatial", "Spatial")),
                            description="SlotFlow's components (Table 3)"),
    "controlled": TableLayout(_MAIN[1:], rows="declared", description="controlled comparison (Table 4)"),
    "latency": TableLayout(measure="latency", baseline="a2a", description="act() time per policy, x A2A"),
}
