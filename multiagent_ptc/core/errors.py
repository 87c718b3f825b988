"""Errors the core raises: each carries a one-line message meant for the user."""


class ScenarioError(ValueError):
    """A scenario value breaks a rule. ``str()`` is one line: ``field: rule (got value)``."""

    def __init__(self, field: str, rule: str, got=None, source: str | None = None):
        self.field = field
        self.rule = rule
        self.got = got
        self.source = source
        msg = f"{field}: {rule}"
        if got is not None:
            text = repr(got)
            if len(text) > 80:
                text = text[:77] + "..."
            msg += f" (got {text})"
        if source:
            msg = f"{source}: {msg}"
        super().__init__(msg)

    def with_source(self, source: str) -> "ScenarioError":
        return ScenarioError(self.field, self.rule, self.got, source)


class SimulationDiverged(RuntimeError):
    """The closed loop left the finite/bounded region; the run stopped there."""

    def __init__(self, step: int, time: float, agent: int, what: str):
        self.step = step
        self.time = time
        self.agent = agent
        self.what = what
        super().__init__(
            f"diverged at step {step} (t = {time:.4f} s), agent {agent + 1}: {what}; "
            "hint: use a smaller simulation.dt or set simulation.torque_limit"
        )
