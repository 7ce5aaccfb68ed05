"""background: re-texture the table, floor and walls with procedural textures (Level 1)."""
from __future__ import annotations

from dataclasses import dataclass

from robustbench_sf.perturbations.base import Perturbation
from robustbench_sf.perturbations.textures import draw_params, make_texture
from robustbench_sf.registry import PERTURBATIONS


@PERTURBATIONS.register("background")
@dataclass(frozen=True)
class Background(Perturbation):
    """Each background surface (floor, walls, table top, table legs) gets its own procedural
    texture (checker, stripes, gradient, noise or dots, random colours and scale). The target
    object and the arm keep their look; no physics is touched and the model is not rebuilt."""

    name = "background"
    changes = ("image",)

    def on_model(self, env, rng):
        drawn = {}
        originals = self.saved(env)
        for surface, texid in env.background_textures().items():
            view = env.texture_view(texid)
            if texid not in originals:
                originals[texid] = view.copy()
            params = draw_params(rng)
            view[...] = make_texture(params, view.shape[0], view.shape[1])[..., : view.shape[2]]
            env.camera.upload_texture(texid)
            drawn[surface] = params
        return drawn

    def undo(self, env):
        for texid, original in self.saved(env).items():
            env.texture_view(texid)[...] = original
            env.camera.upload_texture(texid)
        self.forget(env)
