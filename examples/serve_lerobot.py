"""Serve a LeRobot policy to sfbench, from LeRobot's own venv (LeRobot 0.4 wants torch < 2.11;
sfbench pins 2.13, so the two never share an environment).

The whole loop, with the exact commands (tested with lerobot 0.4.4, ACT, CPU):

    # 1. sfbench's venv: demos, exported in the LeRobot v3.0 layout
    sfbench demos --task close_box --n 50 --image-size 84 --out data/demos/close_box_84
    sfbench export --data data/demos/close_box_84 --out lerobot/close_box --format lerobot

    # 2. LeRobot's venv: train on them (no hub access needed; ACT's ImageNet backbone switched off)
    python3 -m venv lerobot-venv && lerobot-venv/bin/pip install lerobot==0.4.4
    lerobot-venv/bin/pip install msgpack             # the protocol's wire format (LeRobot lacks it)
    lerobot-venv/bin/pip install --no-deps -e .      # sfbench's protocol module only (numpy, msgpack)
    lerobot-venv/bin/lerobot-train --dataset.repo_id=sfbench/close_box --dataset.root=lerobot/close_box \\
        --dataset.video_backend=pyav --policy.type=act --policy.pretrained_backbone_weights=null \\
        --policy.device=cpu --policy.push_to_hub=false --steps=20000 --batch_size=8 --wandb.enable=false \\
        --output_dir=outputs/act_close_box

    # 3. LeRobot's venv: serve it
    lerobot-venv/bin/python examples/serve_lerobot.py \\
        --checkpoint outputs/act_close_box/checkpoints/last/pretrained_model --port 5555

    # 4. sfbench's venv: evaluate it like any policy (records keyed by the served name and checkpoint)
    sfbench run --task close_box --policy remote --address 127.0.0.1:5555 --level 0 --level 2 -c pos

Observation mapping: sfbench's newest camera frame (uint8 H x W x 3) -> ``observation.images.front``
(float 0..1, 3 x H x W); its newest state (7,) -> ``observation.state``; the predicted chunk is
un-normalised by the checkpoint's own post-processor and handed back whole; sfbench executes its
first ``--n-action-steps`` actions, then asks again.
"""
from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np
import torch

from robustbench_sf.run.remote import PolicyServer


class LeRobotAdapter:
    """A LeRobot checkpoint behind sfbench's Policy interface (what ``PolicyServer`` serves)."""

    history_steps = 1  # sfbench sends its executed-action history; LeRobot policies ignore it

    def __init__(self, checkpoint: str, n_action_steps: int, name: str):
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        cfg = PreTrainedConfig.from_pretrained(checkpoint)
        cfg.device = "cpu"
        self.model = get_policy_class(cfg.type).from_pretrained(checkpoint, config=cfg).eval()
        self.pre, self.post = make_pre_post_processors(policy_cfg=cfg, pretrained_path=checkpoint)
        self.name, self.n_obs_steps, self.n_action_steps = name, 1, n_action_steps
        self.horizon = int(getattr(cfg, "chunk_size", None) or getattr(cfg, "horizon", n_action_steps))
        image = cfg.input_features["observation.images.front"]
        self.train_meta = {"image_size": int(image.shape[-1])}
        self.task = json.loads((Path(checkpoint) / "train_config.json").read_text()).get("dataset", {}).get("repo_id")

    def reset(self) -> None:
        self.model.reset()

    def pad_action(self, state: np.ndarray) -> np.ndarray:
        return np.concatenate([state[:6], [-1.0]]).astype(np.float32)  # "hold", gripper open

    @torch.no_grad()
    def act(self, window: dict, rng: np.random.Generator) -> np.ndarray:
        image = torch.from_numpy(np.ascontiguousarray(window["images"][-1])).permute(2, 0, 1).float() / 255.0
        state = torch.from_numpy(np.ascontiguousarray(window["states"][-1]))
        batch = {"observation.images.front": image[None], "observation.state": state[None], "task": [self.task or ""]}
        chunk = self.model.predict_action_chunk(self.pre(batch))  # (1, T, 7), normalised
        return self.post(chunk)[0].cpu().numpy().astype(np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True, help="a LeRobot pretrained_model directory")
    parser.add_argument("--port", type=int, default=5555)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--n-action-steps", type=int, default=8, help="actions sfbench executes per chunk")
    parser.add_argument("--name", default="lerobot_act", help="the policy name sfbench records")
    args = parser.parse_args()
    weights = Path(args.checkpoint) / "model.safetensors"
    checkpoint_id = hashlib.blake2b(weights.read_bytes(), digest_size=6).hexdigest()
    server = PolicyServer(LeRobotAdapter(args.checkpoint, args.n_action_steps, args.name), args.host, args.port,
                          checkpoint=checkpoint_id)
    print(f"serving {args.name} ({checkpoint_id}) on {server.address}", flush=True)
    server.serve_forever()


if __name__ == "__main__":
    main()
