"""sfbench's own conditions beyond the paper's five shifts (not in the paper's tables; its protocol is
unchanged): a viewpoint shift, a dynamics shift, sensor noise, the target's appearance, an
inference delay, the table's height, distractors and image blur / compression. The six axes of
the robustness profile (camera, dynamics, pixel noise, appearance, table height, distractors) have
four doses each besides level 0, at a quarter, a half, three quarters and all of the largest one;
delay and blur two; pixel noise also has its ``dose_max`` alone (``noise_32``: ``noise_24`` adds flicker and
proprioceptive noise). Registered through the
``sfbench.conditions`` entry point, so every command knows them (``sfbench list``)."""
from robustbench_sf.protocol.conditions import Condition

CONDITIONS = {c.name: c for c in [
    Condition("camera_25mm", "camera moved up to 2.5 cm per axis, turned up to 0.025 rad, zoomed up to 1.25 degrees",
              (("camera", {"max_shift": 0.025}),)),
    Condition("camera_5cm", "camera moved up to 5 cm per axis, turned up to 0.05 rad, zoomed up to 2.5 degrees",
              (("camera", {"max_shift": 0.05}),)),
    Condition("camera_75mm", "camera moved up to 7.5 cm per axis, turned up to 0.075 rad, zoomed up to 3.75 degrees",
              (("camera", {"max_shift": 0.075}),)),
    Condition("camera_10cm", "camera moved up to 10 cm per axis, turned up to 0.1 rad, zoomed up to 5 degrees",
              (("camera", {"max_shift": 0.10}),)),
    Condition("dynamics_25", "target friction and mass and arm damping each scaled within [1/1.25, 1.25]",
              (("dynamics", {"spread": 0.25}),)),
    Condition("dynamics_50", "target friction and mass and arm damping each scaled within [1/1.5, 1.5]",
              (("dynamics", {"spread": 0.5}),)),
    Condition("dynamics_75", "target friction and mass and arm damping each scaled within [1/1.75, 1.75]",
              (("dynamics", {"spread": 0.75}),)),
    Condition("dynamics_100", "target friction and mass and arm damping each scaled within [1/2, 2]",
              (("dynamics", {"spread": 1.0}),)),
    Condition("noise_4", "Gaussian pixel noise of std 4 (0-255) on every frame the policy sees",
              (("sensor_noise", {"pixel_std": 4.0}),)),
    Condition("noise_8", "Gaussian pixel noise of std 8 (0-255) on every frame the policy sees",
              (("sensor_noise", {"pixel_std": 8.0}),)),
    Condition("noise_16", "Gaussian pixel noise of std 16 (0-255) on every frame the policy sees",
              (("sensor_noise", {"pixel_std": 16.0}),)),
    Condition("noise_24", "Gaussian pixel noise of std 24 and +-20 % exposure flicker on every frame, "
              "proprioceptive noise of std 5 mm / 5 mrad", (("sensor_noise", {"pixel_std": 24.0, "exposure": 0.2,
                                                                             "state_std": 0.005}),)),
    Condition("noise_32", "Gaussian pixel noise of std 32 (0-255) on every frame the policy sees (the axis's dose_max, "
              "pixel noise alone)", (("sensor_noise", {"pixel_std": 32.0}),)),
    Condition("blur_1px", "every frame the policy sees blurred by a Gaussian of std 1 px",
              (("image_corruption", {"blur_px": 1.0}),)),
    Condition("blur_2px_jpeg_20", "every frame blurred by a Gaussian of std 2 px, then JPEG-compressed at quality 20",
              (("image_corruption", {"blur_px": 2.0, "jpeg_quality": 20}),)),
    Condition("appearance_25", "the target object's colour moved a quarter of the way toward a colour drawn per "
              "episode", (("appearance", {"strength": 0.25}),)),
    Condition("appearance_50", "the target object's colour moved half-way toward a colour drawn per episode",
              (("appearance", {"strength": 0.5}),)),
    Condition("appearance_75", "the target object's colour moved three quarters of the way toward a colour drawn "
              "per episode", (("appearance", {"strength": 0.75}),)),
    Condition("appearance_100", "the target object recoloured to a colour drawn per episode (parts keep their "
              "contrast)", (("appearance", {"strength": 1.0}),)),
    Condition("table_2cm", "the table top (and everything on it) raised or lowered by up to 2 cm, the robot in place",
              (("table_height", {"max_shift": 0.02}),)),
    Condition("table_4cm", "the table top (and everything on it) raised or lowered by up to 4 cm, the robot in place",
              (("table_height", {"max_shift": 0.04}),)),
    Condition("table_6cm", "the table top (and everything on it) raised or lowered by up to 6 cm, the robot in place",
              (("table_height", {"max_shift": 0.06}),)),
    Condition("table_8cm", "the table top (and everything on it) raised or lowered by up to 8 cm, the robot in place",
              (("table_height", {"max_shift": 0.08}),)),
    Condition("distractors_1", "1 object of drawn shape, size and colour on the table, clear of the task and the "
              "arm's paths (visual only)", (("distractors", {"count": 1}),)),
    Condition("distractors_2", "2 objects of drawn shape, size and colour on the table, clear of the task and the "
              "arm's paths (visual only)", (("distractors", {"count": 2}),)),
    Condition("distractors_3", "3 objects of drawn shape, size and colour on the table, clear of the task and the "
              "arm's paths (visual only)", (("distractors", {"count": 3}),)),
    Condition("distractors_4", "4 objects of drawn shape, size and colour on the table, clear of the task and the "
              "arm's paths (visual only)", (("distractors", {"count": 4}),)),
    Condition("delay_1", "the scene moves on 1 control step (50 ms) while the policy computes each chunk",
              (("inference_delay", {"steps": 1}),)),
    Condition("delay_2", "the scene moves on 2 control steps (100 ms) while the policy computes each chunk",
              (("inference_delay", {"steps": 2}),)),
]}
