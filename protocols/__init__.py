"""Protocols: a paper's conditions, tables, profiles' per-policy settings and comparisons as one
registered object (``robustbench_sf.protocol.definition.Protocol``), installed as ``robustbench_sf.protocols``.

    slotflow_paper.py   the SlotFlow paper's protocol (the default)
"""
