"""A vla-eval model server built as vla-eval's own are (their ``PredictModelServer``, served by
their ``serve``), for the ``--policy vla-eval`` tests. Run as a script: ``python vla_eval_echo.py
PORT LOG``. It answers each observation with an action that holds the arm where it is (the
observed end-effector pose, gripper open) and appends one JSON line per observation to LOG: the
image's shape and dtype, the state's shape and the task description it was sent."""
from __future__ import annotations

import json
import sys

import numpy as np
from vla_eval.model_servers.predict import PredictModelServer
from vla_eval.model_servers.serve import serve


class HoldStill(PredictModelServer):
    def __init__(self, log: str):
        super().__init__()
        self.log = log

    def predict(self, obs, ctx):
        image, state = obs["images"]["front"], np.asarray(obs["state"], dtype=np.float32)
        with open(self.log, "a") as f:
            f.write(json.dumps({"image": [list(image.shape), str(image.dtype)], "state": list(state.shape),
                                "task": obs.get("task_description"), "step": ctx.step}) + "\n")
        action = state.copy()
        action[6] = -1.0
        return {"actions": action}


if __name__ == "__main__":
    serve(HoldStill(sys.argv[2]), "127.0.0.1", int(sys.argv[1]))
