"""A RealSense D435-like depth sensor and colour camera for `gen_scenes.py --style real`.

Depth (`realsense_depth`), from the renderer's exact optical depth in metres: stereo occlusion
holes left of foreground edges (the left imager is the reference; 50 mm baseline), flying pixels
mixing foreground and background across depth edges, a per-image scale error, smooth
low-frequency error, disparity noise and 1/8-pixel disparity quantisation (both make the error
grow as z^2), holes on a share of very dark and of saturated pixels, random elliptical dropouts,
and nothing outside 0.17-3 m. Colour (`augment_rgb`): exposure, white balance, gamma, vignetting,
a lamp-like brightness gradient, mild blur, shot and read noise, and sometimes JPEG
re-compression."""
import io

import numpy as np
from PIL import Image
from scipy import ndimage

BASELINE = 0.050        # m, D435 stereo baseline
SUBPIXEL = 1 / 8        # disparity quantisation step, px
Z_MIN, Z_MAX = 0.17, 3.0


def occlusion_holes(disp, max_shift=96):
    """Pixels the right imager cannot see: a nearer pixel k columns to the right shifts more than
    k columns further (disparity difference above k)."""
    hidden = np.zeros(disp.shape, bool)
    for k in range(1, max_shift):
        hidden[:, :-k] |= disp[:, k:] - disp[:, :-k] > k
    return hidden


def flying_pixels(z, rng, jump=0.03, share=0.5):
    """Depth-edge pixels (a jump over `jump` m within 3 x 3) replaced by a random mix of the
    nearest and farthest neighbour, as stereo matching blends both sides."""
    near, far = ndimage.minimum_filter(z, 3), ndimage.maximum_filter(z, 3)
    edge = (far - near > jump) & (rng.random(z.shape) < share)
    t = rng.random(z.shape)
    out = z.copy()
    out[edge] = (t * near + (1 - t) * far)[edge]
    return out, far - near > jump


def smooth_field(shape, rng, scale, cells):
    """Smooth noise: a coarse Gaussian grid of `cells` rows, upsampled bicubically."""
    h, w = shape
    grid = rng.normal(0, scale, (cells, max(2, cells * w // h)))
    return ndimage.zoom(grid, (h / grid.shape[0], w / grid.shape[1]), order=3)[:h, :w]


def ellipses(shape, rng, count):
    """A mask of `count` random ellipses of 3-25 px radius."""
    h, w = shape
    yy, xx = np.mgrid[:h, :w]
    out = np.zeros(shape, bool)
    for _ in range(count):
        cy, cx = rng.uniform(0, h), rng.uniform(0, w)
        a, b, t = rng.uniform(3, 25), rng.uniform(3, 12), rng.uniform(0, np.pi)
        u = (xx - cx) * np.cos(t) + (yy - cy) * np.sin(t)
        v = -(xx - cx) * np.sin(t) + (yy - cy) * np.cos(t)
        out |= (u / a) ** 2 + (v / b) ** 2 <= 1
    return out


def realsense_depth(z, rgb, fx, rng):
    """Noisy depth in metres (0 = no reading) from exact depth `z` and the rendered colour."""
    fb = fx * BASELINE
    hidden = occlusion_holes(fb / z)
    z, edges = flying_pixels(z, rng)
    z = z * rng.normal(1.0, 0.006) + smooth_field(z.shape, rng, rng.uniform(0.5, 2.0) * 1e-3, 12) * (1 + z)
    disp = fb / z + rng.normal(0, rng.uniform(0.03, 0.08), z.shape)
    disp = np.maximum(np.round(disp / SUBPIXEL) * SUBPIXEL, SUBPIXEL)
    out = fb / disp
    grey = rgb.astype(np.float32).mean(2)
    holes = hidden & (rng.random(z.shape) < 0.9)
    holes |= edges & (rng.random(z.shape) < 0.15)
    holes |= (grey < rng.uniform(8, 25)) & (rng.random(z.shape) < rng.uniform(0.1, 0.5))
    holes |= (rgb.min(2) > 250) & (rng.random(z.shape) < rng.uniform(0.5, 1.0))
    holes |= ellipses(z.shape, rng, int(rng.integers(0, 6)))
    holes |= (out < Z_MIN) | (out > Z_MAX)
    out[holes] = 0
    return out


def shading(shape, rng):
    """Vignetting (up to 35 % darker corners) times a linear brightness gradient of up to
    +-25 % across the frame (a lamp to one side)."""
    h, w = shape
    yy, xx = np.mgrid[:h, :w]
    u, v = (xx - w / 2) / (w / 2), (yy - h / 2) / (h / 2)
    t = rng.uniform(0, 2 * np.pi)
    return (1 - rng.uniform(0, 0.35) * (u ** 2 + v ** 2) / 2) * (1 + rng.uniform(0, 0.25) * (u * np.cos(t) + v * np.sin(t)))


def augment_rgb(rgb, rng):
    """The rendered colour as a webcam-class sensor would record it (uint8 in, uint8 out)."""
    x = rgb.astype(np.float32) / 255
    x = x * rng.uniform(0.75, 1.25) * rng.uniform(0.92, 1.08, 3)  # exposure, white balance
    x = np.clip(x, 0, 1) ** rng.uniform(0.8, 1.25)
    x = x * shading(x.shape[:2], rng)[..., None]
    sigma = rng.uniform(0, 1.0)
    if sigma > 0.3:
        x = ndimage.gaussian_filter(x, (sigma, sigma, 0))
    x = x + rng.normal(0, 1, x.shape) * np.sqrt(rng.uniform(0, 1e-4) * x + rng.uniform(1e-6, 1e-4))
    out = (np.clip(x, 0, 1) * 255 + 0.5).astype(np.uint8)
    if rng.random() < 0.3:
        buf = io.BytesIO()
        Image.fromarray(out).save(buf, "JPEG", quality=int(rng.integers(50, 90)))
        out = np.asarray(Image.open(buf).convert("RGB"))
    return out
