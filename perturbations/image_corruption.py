"""image_corruption: the camera's frames are blurred and JPEG-compressed before the policy sees them."""
from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.registry import PERTURBATIONS


@PERTURBATIONS.register("image_corruption")
@dataclass(frozen=True)
class ImageCorruption(Perturbation):
    """Every frame the policy sees is blurred by a Gaussian of std ``blur_px`` (px, within each
    colour channel) and then, with ``jpeg_quality`` > 0, JPEG-encoded at that quality (1-100, as
    Pillow's encoder reads it) and decoded again, as an out-of-focus or compressed camera stream is.
    Deterministic (no draws): a frame always gets the same corruption. Applied after rendering
    (``on_observation``): the simulation, the recorded videos, the proprioception and the privileged
    expert are untouched, so a blind policy's records equal its level 0 records."""

    blur_px: float = 1.0
    """Std (px) of the Gaussian blur (the dose; 0: none)."""
    jpeg_quality: int = 0
    """JPEG quality the frame is re-encoded at (1 worst .. 100 best; 0: not encoded)."""

    name = "image_corruption"
    changes = ("image",)
    dose, dose_max = "blur_px", 2.0
    identity = {"blur_px": 0.0, "jpeg_quality": 0}
    limits = {"blur_px": (0.0, 8.0), "jpeg_quality": (0, 100)}

    def on_observation(self, obs, rng):
        if not self.blur_px and not self.jpeg_quality:
            return obs
        image = obs["image"]
        if self.blur_px:
            from scipy.ndimage import gaussian_filter

            blurred = gaussian_filter(image.astype(np.float32), sigma=(self.blur_px, self.blur_px, 0.0), mode="nearest")
            image = np.clip(np.rint(blurred), 0, 255).astype(np.uint8)
        if self.jpeg_quality:
            from PIL import Image

            buf = io.BytesIO()
            Image.fromarray(image).save(buf, format="JPEG", quality=int(self.jpeg_quality))
            image = np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("RGB"), dtype=np.uint8)
        return {**obs, "image": image}
