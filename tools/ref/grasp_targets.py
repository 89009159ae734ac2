"""Grasp training targets. From an object mask: GR-ConvNet-style per-pixel quality, angle (as cos
2θ, sin 2θ) and width maps for a parallel-jaw gripper closing across the object's minor axis at
its centre (the antipodal grasp of a convex object), plus the matching Cornell-style rectangle.
From grasp rectangles (the executed labels of tools/scenes/grasp_labels.py): the maps as
GR-ConvNet draws them from Cornell's and Jacquard's rectangles (rectangles_maps)."""
import numpy as np


def principal_axes(mask):
    ys, xs = np.nonzero(mask)
    c = np.array([xs.mean(), ys.mean()])
    cov = np.cov(np.stack([xs - c[0], ys - c[1]]))
    evals, evecs = np.linalg.eigh(cov)
    return c, evecs[:, 1], evecs[:, 0]  # centre, major, minor axis (x, y)


def extent(mask, c, axis):
    ys, xs = np.nonzero(mask)
    proj = (xs - c[0]) * axis[0] + (ys - c[1]) * axis[1]
    return proj.max() - proj.min() + 1.0


def grasp_maps(mask, max_width_px=150.0):
    """(quality, angle, width_px) maps for one object mask (H x W bool); the angle follows
    GR-ConvNet's convention: the opening axis points along (cos θ, -sin θ) in (x, y)."""
    h, w = mask.shape
    q = np.zeros((h, w), np.float32)
    ang = np.zeros((h, w), np.float32)
    wid = np.zeros((h, w), np.float32)
    if mask.sum() < 10:
        return q, ang, wid
    c, major, minor = principal_axes(mask)
    theta = np.arctan2(-minor[1], minor[0])
    theta = (theta + np.pi / 2) % np.pi - np.pi / 2
    open_px = min(extent(mask, c, minor) * 1.2 + 4.0, max_width_px)
    yy, xx = np.mgrid[0:h, 0:w]
    along = (xx - c[0]) * major[0] + (yy - c[1]) * major[1]
    across = (xx - c[0]) * minor[0] + (yy - c[1]) * minor[1]
    sig_a = max(extent(mask, c, major) / 6.0, 2.0)
    sig_c = max(extent(mask, c, minor) / 8.0, 1.5)
    q = np.exp(-0.5 * ((along / sig_a) ** 2 + (across / sig_c) ** 2)).astype(np.float32) * mask
    ang[:] = theta
    wid[:] = open_px
    return q, ang * (q > 0.05), wid * (q > 0.05)


def grasp_rectangle(mask):
    """(centre_x, centre_y, angle, opening width px, jaw px) of the target grasp."""
    c, major, minor = principal_axes(mask)
    theta = (np.arctan2(-minor[1], minor[0]) + np.pi / 2) % np.pi - np.pi / 2
    open_px = extent(mask, c, minor) * 1.2 + 4.0
    return float(c[0]), float(c[1]), float(theta), float(open_px), float(open_px / 2)


def rect_corners(cx, cy, ang, length, width):
    """The rectangle's four corners (x, y), as GR-ConvNet's Grasp.as_gr."""
    xo, yo = np.cos(ang), np.sin(ang)
    y1, x1 = cy + length / 2 * yo, cx - length / 2 * xo
    y2, x2 = cy - length / 2 * yo, cx + length / 2 * xo
    return np.array([[x1 - width / 2 * yo, y1 - width / 2 * xo], [x2 - width / 2 * yo, y2 - width / 2 * xo],
                     [x2 + width / 2 * yo, y2 + width / 2 * xo], [x1 + width / 2 * yo, y1 + width / 2 * xo]])


def rectangles_maps(rects, shape, max_width_px=150.0):
    """(quality, angle, width_px) maps from grasp rectangles (x, y, angle, opening px, jaw px), as
    GR-ConvNet's GraspRectangles.draw: each rectangle's centre third along the opening axis (its
    full jaw width across) gets quality 1, its angle and its opening (clipped to max_width_px);
    where rectangles overlap, the narrowest one's angle and width stand, so that each pixel's
    angle and width belong to one grasp. (GR-ConvNet lets the later one stand; with an object's
    many executed grasps of random yaw that is a random one per pixel, and the net, regressing,
    learns the mean of their angles.) Same conventions as grasp_maps (opening axis along
    (cos θ, -sin θ))."""
    from skimage.draw import polygon
    h, w = shape
    q = np.zeros((h, w), np.float32)
    ang = np.zeros((h, w), np.float32)
    wid = np.zeros((h, w), np.float32)
    for cx, cy, a, length, jaw in sorted(rects, key=lambda r: -r[3]):
        c = rect_corners(cx, cy, a, length / 3.0, jaw)
        rr, cc = polygon(c[:, 1], c[:, 0], (h, w))
        q[rr, cc] = 1.0
        ang[rr, cc] = (a + np.pi / 2) % np.pi - np.pi / 2
        wid[rr, cc] = min(length, max_width_px)
    return q, ang, wid
