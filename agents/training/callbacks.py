"""SB3 callbacks of a training run: evaluation on the same held-out scenarios every time, saving
the best agent as a loadable agent directory, and logging the touchdown statistics."""

from __future__ import annotations

from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from ..learned import save_agent


class ScenarioEvalCallback(EvalCallback):
    """EvalCallback that rewinds the :class:`~agents.training.envs.ScenarioCycle` before each
    evaluation, so every evaluation flies the same scenarios."""

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self.eval_env.env_method("rewind")
        return super()._on_step()


class SaveAgentCallback(BaseCallback):
    """Saves the agent (model, VecNormalize, agent.json) into ``directory`` when called (as
    EvalCallback's ``callback_on_new_best``)."""

    def __init__(self, directory: Path, meta: dict) -> None:
        super().__init__()
        self.directory, self.meta = Path(directory), meta

    def _on_step(self) -> bool:
        meta = dict(self.meta, num_timesteps=int(self.model.num_timesteps))
        save_agent(self.directory, self.model, self.model.get_vec_normalize_env(), meta)
        return True


class TouchdownStatsCallback(BaseCallback):
    """Logs the mean touchdown miss distance [m] and speed [m/s] of the episodes that ended in
    each rollout (``rollout/miss_distance``, ``rollout/touchdown_speed``)."""

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            if "miss_distance" in info:
                self.logger.record_mean("rollout/miss_distance", float(info["miss_distance"]))
                self.logger.record_mean("rollout/touchdown_speed", float(info["touchdown_speed"]))
        return True
