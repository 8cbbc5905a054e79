"""The paper's KeypointNet loss: L = alpha * L_mse + (1 - alpha) * L_ned (eqs. 1-4), alpha = 0.618.

- L_mse: mean squared error between the predicted heat maps (the network's linear output) and the
  target Gaussians (unit peak at visible keypoints, zero maps for hidden ones), over all heat maps and
  pixels (eq. 2). The paper's plain mean is ``fg_weight = 0``; by default target pixels weigh more
  (1 + fg_weight * S) because a 2.5-pixel Gaussian covers 0.2 % of a 128x128 map and the plain mean
  lets a network sit at "nothing anywhere" for many epochs, which this CPU cannot afford.
- L_ned: mean Euclidean distance between predicted and true keypoint locations in normalised image
  coordinates (x / W, y / H), over keypoints labelled visible only (eqs. 3-4). The paper takes the
  arg-max location; arg-max has no gradient, so training uses a soft arg-max (the expectation under
  the normalised mass relu(S)^2), and inference the arg-max (:func:`perception.detect.decode_heatmaps`).
"""

from __future__ import annotations

import torch

ALPHA = 0.618
SIGMA_PX = 2.5
"""Standard deviation of the target Gaussians in heat-map pixels."""


def gaussian_targets(keypoints: torch.Tensor, visible: torch.Tensor, size: int,
                     sigma: float = SIGMA_PX) -> torch.Tensor:
    """Target maps B x K x S x S: a unit-peak Gaussian at each visible keypoint (pixels), zeros otherwise."""
    coords = torch.arange(size, dtype=keypoints.dtype, device=keypoints.device)
    dx = coords[None, None, None, :] - keypoints[..., 0, None, None]
    dy = coords[None, None, :, None] - keypoints[..., 1, None, None]
    maps = torch.exp(-(dx ** 2 + dy ** 2) / (2 * sigma ** 2))
    return maps * visible[..., None, None].to(maps.dtype)


def soft_argmax(heat: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """Expected (x, y) in pixels per map under the mass relu(heat)^2 (normalised): B x K x 2.

    Unlike a softmax this does not saturate on the arg-max pixel of a noisy early map, and on a clean
    Gaussian peak it gives the peak's centre.
    """
    _, _, h, w = heat.shape
    mass = torch.relu(heat) ** 2 + eps
    prob = mass / mass.sum(dim=(-1, -2), keepdim=True)
    xs = torch.arange(w, dtype=heat.dtype, device=heat.device)
    ys = torch.arange(h, dtype=heat.dtype, device=heat.device)
    x = (prob.sum(dim=2) * xs).sum(dim=-1)
    y = (prob.sum(dim=3) * ys).sum(dim=-1)
    return torch.stack([x, y], dim=-1)


def mse_loss(logits: torch.Tensor, targets: torch.Tensor, fg_weight: float = 10.0) -> torch.Tensor:
    """Eq. 2 on the heat maps, with optional extra weight on target pixels."""
    diff2 = (logits - targets) ** 2
    if fg_weight:
        diff2 = diff2 * (1.0 + fg_weight * targets)
    return diff2.mean()


def ned_loss(logits: torch.Tensor, keypoints: torch.Tensor, visible: torch.Tensor) -> torch.Tensor:
    """Eq. 3 over visible keypoints (eq. 4); zero when no keypoint in the batch is visible."""
    h, w = logits.shape[-2:]
    pred = soft_argmax(logits)
    scale = torch.tensor([w, h], dtype=logits.dtype, device=logits.device)
    dist = torch.linalg.norm((pred - keypoints) / scale, dim=-1)
    mask = visible.to(logits.dtype)
    n = mask.sum()
    if n == 0:
        return logits.sum() * 0.0
    return (dist * mask).sum() / n


def keypoint_loss(logits: torch.Tensor, keypoints: torch.Tensor, visible: torch.Tensor,
                  alpha: float = ALPHA, fg_weight: float = 10.0,
                  sigma: float = SIGMA_PX) -> tuple[torch.Tensor, dict[str, float]]:
    """Eq. 1: total loss and its parts (for logging). keypoints B x K x 2 crop pixels, visible B x K."""
    targets = gaussian_targets(keypoints, visible, logits.shape[-1], sigma)
    mse = mse_loss(logits, targets, fg_weight)
    ned = ned_loss(logits, keypoints, visible)
    total = alpha * mse + (1 - alpha) * ned
    return total, {"loss": float(total.detach()), "mse": float(mse.detach()), "ned": float(ned.detach())}
