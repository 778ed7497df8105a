"""A circuit and its (native) body as a batched TorchRL environment.

The action drives one named input port of the circuit (for instance the CPGs' ``cpg.z``, which
sets their bifurcation parameter, eqs 1-3 and 8, or the body's muscle ``body.command``): it
replaces whatever fed that input (a wire, a constant) by a :class:`~neurobody.blocks.held.HeldInput`
the environment writes before each step, held over its ``control_steps`` RK4 steps. The
observations are named state or output ports, nested by block (``("phase", "phi")``); the reward
is a named port with one value per system, such as the performance ``performance.E`` (eqs 20-25).
Every spec is derived from the ports' declared shapes, with a leading batch dimension ``[B]``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from ..blocks.held import HeldInput
from ..circuit import Circuit, PortRef, WiringError, parse_ref
from ..live import LiveRun
from ..simulator import Simulator

__all__ = ["CircuitEnv"]


class CircuitEnv(EnvBase):
    """``batch`` systems of ``circuit`` as one TorchRL environment of batch size ``[batch]``.

    Args:
        circuit: the circuit (with a native body, e.g. the mass-spring's).
        action: the input port the action drives, ``"block.port"``.
        observations: the state or output ports observed, each under the key ``(block, port)``.
        reward: the port read as the reward, of shape ``(1,)`` (e.g. ``"performance.E"``).
        batch: systems stepped together.
        dt: the RK4 step (s).
        control_steps: RK4 steps per environment step (the action held over them).
        action_bounds: ``(low, high)`` of the action (a bounded spec), or ``None`` (unbounded).
        max_steps: environment steps after which a system is truncated (``None``: never).
        initial_state: ``initial_state(batch)`` -> the circuit's state TensorDict to start from;
            default ``circuit.initial_state``. The action starts at the value the input read there.
        action_block: the name of the added :class:`~neurobody.blocks.held.HeldInput` block.
        fused: step the control steps through the fused step (:mod:`neurobody.fused`: one C++
            call per environment step, which also reads the observations and the reward,
            through a :class:`~neurobody.live.LiveRun`); where the circuit cannot be fused (or
            needs gradients), the steps go down the simulator's fallback chain
            (:data:`~neurobody.stepping.FALLBACK`), with a warning naming why. ``False``: always
            eagerly.

    A system whose state stops being finite is terminated. ``"_reset"`` masks reset only the
    systems they mark.
    """

    def __init__(
        self,
        circuit: Circuit,
        action: str,
        observations: Sequence[str],
        reward: str,
        batch: int,
        dt: float,
        control_steps: int = 1,
        action_bounds: tuple[float, float] | None = None,
        max_steps: int | None = None,
        initial_state: Callable[[int], TensorDict] | None = None,
        action_block: str = "action",
        fused: bool = True,
    ) -> None:
        if int(batch) < 1 or int(control_steps) < 1:
            raise ValueError(f"batch and control_steps must be >= 1, got batch={batch}, control_steps={control_steps}")
        if max_steps is not None and int(max_steps) < 1:
            raise ValueError(f"max_steps must be >= 1 or None, got {max_steps}")
        super().__init__(batch_size=torch.Size([int(batch)]))
        self._first_state = initial_state or circuit.initial_state
        target = parse_ref(action)
        if target.block not in circuit.blocks or target.port not in circuit.blocks[target.block].ports("input"):
            raise WiringError(f"the action {target} is not an input port of the circuit")
        shape = circuit.blocks[target.block].ports("input")[target.port].shape
        start = self._first_state(int(batch))
        held = HeldInput(shape, initial=circuit.input_value(target, *circuit.pack(start)))
        self.circuit = circuit.rewired({action_block: held}, [(PortRef(action_block, "value"), target)])
        self.action_target, self._action_block = target, action_block
        self.control_steps = int(control_steps)
        self.simulator = Simulator(
            self.circuit,
            dt,
            every=self.control_steps,
            chunk=self.control_steps,
            stepping="fused" if fused else "eager",
            progress=False,
        )
        self.max_steps = None if max_steps is None else int(max_steps)
        resolved = [self.circuit.resolve(k) for k in observations]
        if not resolved:
            raise ValueError("observe at least one port")
        self._observed = [ref for ref, _ in resolved]
        self._reward, reward_shape = self.circuit.resolve(reward)
        if reward_shape != (1,):
            raise ValueError(f"the reward {self._reward} has shape {reward_shape}; it needs one value per system (1,)")

        b, f64 = int(batch), torch.float64
        self.observation_spec = Composite(
            {(r.block, r.port): Unbounded(shape=(b, *s), dtype=f64) for r, s in resolved}, shape=(b,)
        )
        if action_bounds is None:
            self.action_spec = Unbounded(shape=(b, *shape), dtype=f64)
        else:
            low, high = (float(v) for v in action_bounds)
            if not low < high:
                raise ValueError(f"action_bounds must be (low, high) with low < high, got {action_bounds}")
            self.action_spec = Bounded(low=low, high=high, shape=(b, *shape), dtype=f64)
        self.reward_spec = Unbounded(shape=(b, 1), dtype=f64)
        flag = Categorical(2, shape=(b, 1), dtype=torch.bool)
        self.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(b,))
        self._steps = torch.zeros(b, dtype=torch.long)
        # the systems, stepped call by call; a step reads the observations and the reward (a
        # port may be both) at its end, in the fused call where there is one
        read = [str(k) for k in dict.fromkeys([*self._observed, self._reward])]
        self._live = LiveRun(self.simulator, self._start_state(b), read=read)
        rows = self.circuit.discrete_rows(action_block, ["value"])
        self._action_rows = slice(rows[0], rows[-1] + 1)

    # -- EnvBase ------------------------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        b = self.batch_size[0]
        yc, yd = self.circuit.pack(self._start_state(b))
        mask = None if tensordict is None else tensordict.get("_reset", None)
        live = self._live
        if mask is None:
            live.yc, live.yd = yc, yd
            self._steps.zero_()
        else:
            rows = mask.reshape(b).to(torch.bool)
            live.yc, live.yd = torch.where(rows, yc, live.yc), torch.where(rows, yd, live.yd)
            self._steps[rows] = 0
        flags = torch.zeros(b, 1, dtype=torch.bool)
        return self._observe({"done": flags, "terminated": flags.clone(), "truncated": flags.clone()})

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        live, b = self._live, self.batch_size[0]
        # the held action's rows of the discrete state, written in place: the live run's own
        # state, which no observation shares (they are copies)
        live.yd[self._action_rows] = tensordict.get(self.action_key).reshape(b, -1).t()
        # a system that stops being finite steps on, its episode ended below
        read = live.advance(self.control_steps, strict=False)
        self._steps.add_(1)  # in place: an attribute set on the module costs more than the add
        if live.finite:
            terminated = torch.zeros(b, 1, dtype=torch.bool)
        else:
            terminated = ~(torch.isfinite(live.yc).all(dim=0) & torch.isfinite(live.yd).all(dim=0)).reshape(b, 1)
        if self.max_steps is None:
            truncated, done = torch.zeros(b, 1, dtype=torch.bool), terminated.clone()
        else:
            truncated = (self._steps >= self.max_steps).reshape(b, 1) & ~terminated
            done = terminated | truncated
        reward = read[str(self._reward)].reshape(b, 1).clone()
        flags = {"reward": reward, "done": done, "terminated": terminated, "truncated": truncated}
        return self._observe(flags, read)

    @property
    def stepping(self) -> str:
        """``"fused"`` while the control steps run through the fused step, else the mode they
        step in (``"eager"`` with ``fused=False``)."""
        return self._live.stepping

    def _set_seed(self, seed: int | None) -> None:
        # the dynamics are deterministic; the seed makes the specs' random actions repeatable
        if seed is not None:
            torch.manual_seed(seed)

    # -- helpers ------------------------------------------------------------------------------------
    def _start_state(self, batch: int) -> TensorDict:
        """The circuit's starting state: the user's (or the circuit's own) with the held action."""
        start = self._first_state(batch)
        held = self.circuit.blocks[self._action_block].initial_state(batch, torch.float64, torch.device("cpu"))
        return start.update({self._action_block: TensorDict(held, batch_size=[batch])})

    def _observe(self, extra: dict[str, Tensor], values: dict[str, Tensor] | None = None) -> TensorDict:
        """The observations (``values``: read at the end of the step, else now) with ``extra``."""
        if values is None:
            values = {
                str(k): v.clone() for k, v in self.circuit.read(self._observed, self._live.yc, self._live.yd).items()
            }
        nested: dict = dict(extra)
        for ref in self._observed:
            nested.setdefault(ref.block, {})[ref.port] = values[str(ref)]
        # unchecked, as torchrl's GymLikeEnv builds its steps' outputs: these are our own tensors
        # of the batch size, and TensorDict()'s checks cost a tenth of a step
        return TensorDict._new_unsafe(nested, batch_size=self.batch_size)
