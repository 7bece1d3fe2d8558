"""MAML's inner loop, shared by MiLa and the MAML baseline: plain gradient steps on a loss of
functional parameters (torch.func.functional_call), differentiable for second-order MAML."""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

Params = dict[str, Tensor]


def gradient_steps(loss_of: Callable[[Params], Tensor], params: Params, names: list[str], lr: float | Params,
                   steps: int, create_graph: bool) -> tuple[Params, list[float]]:
    """`steps` steps of size `lr` on the parameters `names`; the adapted parameters and the loss
    before each step. With create_graph the result stays a function of the given parameters.
    `lr` is one number, or per name a tensor of the parameter's shape (Meta-SGD's learned step
    sizes, which then get the outer gradient whatever create_graph is)."""
    losses = []
    for _ in range(steps):
        loss = loss_of(params)
        losses.append(float(loss.detach()))
        grads = torch.autograd.grad(loss, [params[n] for n in names], create_graph=create_graph, allow_unused=True)
        updated = dict(params)
        for name, grad in zip(names, grads, strict=True):
            if grad is not None:
                # First order: the step's value is kept, its dependence on the parameters is not.
                step = lr[name] if isinstance(lr, dict) else lr
                updated[name] = params[name] - step * (grad if create_graph else grad.detach())
        params = updated
    return params, losses
