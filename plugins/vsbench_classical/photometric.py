"""Photometric visual servoing (Collewet & Marchand, IEEE T-RO 2011): the interaction matrix of
the image intensities and the Levenberg–Marquardt law, on grey images in [0, 1].

Each pixel's intensity I(x, y) moves with the camera as İ = L_I v, where, from the optical-flow
constraint, L_I = −(∇I_x L_x + ∇I_y L_y) with ∇I in normalized image coordinates and L_x, L_y
the interaction matrix of the image point (x, y) at depth Z. The law drives e = I − I* to zero:
v = −λ (H + μ diag H)⁻¹ L_Iᵀ e, H = L_Iᵀ L_I. Velocities are ``[v, ω]`` of the current camera
in its own frame (OpenCV axes), for λ = 1.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

# The gradient is meaningless in the outermost pixels (the Sobel kernel leaves the image).
BORDER = 2


def grey(images: np.ndarray, blur: float = 0.0) -> np.ndarray:
    """uint8 ``(b, H, W, 3)`` RGB images as float32 ``(b, H, W)`` grey in [0, 1], each smoothed
    by a Gaussian of ``blur`` pixels (none at 0)."""
    import cv2
    import numpy as np

    out = np.empty(images.shape[:3], dtype=np.float32)
    for i, image in enumerate(images):
        g = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY).astype(np.float32)
        out[i] = cv2.GaussianBlur(g, (0, 0), blur) if blur > 0 else g
    return out / 255.0


def gradients(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """∂I/∂u and ∂I/∂v of a float32 ``(H, W)`` image in intensity per pixel (Sobel, scaled)."""
    import cv2

    gu = cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gv = cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    return gu, gv


def valid_pixels(depth: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool: the pixels the law uses, inside the border and with a finite depth."""
    import numpy as np

    mask = np.isfinite(depth) & (depth > 0)
    mask[:BORDER] = mask[-BORDER:] = False
    mask[:, :BORDER] = mask[:, -BORDER:] = False
    return mask


def interaction_matrix(
    image: np.ndarray, depth: np.ndarray, camera: np.ndarray, mask: np.ndarray
) -> np.ndarray:
    """``(n, 6)`` float64: L_I of the ``n`` pixels of ``mask`` for a grey ``(H, W)`` image, its
    depth map (metres) and its 3×3 camera matrix."""
    import numpy as np

    fx, fy, cx, cy = camera[0, 0], camera[1, 1], camera[0, 2], camera[1, 2]
    v, u = np.nonzero(mask)
    x = (u - cx) / fx
    y = (v - cy) / fy
    inverse_z = 1.0 / depth[v, u].astype(np.float64)
    gu, gv = gradients(image)
    ix = gu[v, u].astype(np.float64) * fx  # ∂I/∂x in normalized coordinates
    iy = gv[v, u].astype(np.float64) * fy
    lx = np.stack([-inverse_z, 0 * x, x * inverse_z, x * y, -(1 + x * x), y], axis=1)
    ly = np.stack([0 * x, -inverse_z, y * inverse_z, 1 + y * y, -x * y, -x], axis=1)
    return -(ix[:, None] * lx + iy[:, None] * ly)


def lm_matrix(interaction: np.ndarray, mu: float) -> np.ndarray | None:
    """``(6, n)``: (H + μ diag H)⁻¹ L_Iᵀ, or ``None`` where H is singular (no gradient)."""
    import numpy as np

    h = interaction.T @ interaction
    damped = h + mu * np.diag(np.diag(h))
    if not np.isfinite(damped).all() or np.linalg.cond(damped) > 1e12:
        return None
    return np.linalg.solve(damped, interaction.T)
