"""SlotFlow (the paper's method): the Cascaded Foveated Module (CFM) and object-centric conditioning
of the A2A flow. Modules, one idea each:

    backbones.py       feature-map backbones behind one interface (cnn, resnet18, efficientnet_lite0, dinov3)
    slot_attention.py  iterative slot attention (Locatello et al. 2020), N=2 slots
    mask_decoder.py    spatial broadcast mask decoder (slot + xy grid + tokens -> mask logits)
    cascade.py         mask -> crop box -> resized crop, centroids, crop -> global coordinates
    anchor.py          sinusoidal spatial anchor with a zero-initialised scale
    augment.py         stage-1 augmentations (geometry, colour, background replacement with the mask)
    cfm.py             the CFM (coarse + fine stage) and its distillation losses
    distill.py         stage 1: the resumable CFM distillation loop
    policy.py          SlotFlow policies and the ablation variants (registered in pyproject.toml)
"""
