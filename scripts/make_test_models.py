#!/usr/bin/env python3
"""Tiny ONNX models in the YOLOv8/YOLO11 output layouts whose outputs are computed from the pixels.

Usage: scripts/.venv-onnx/bin/python scripts/make_test_models.py OUTDIR

No trained person detector with a clean licence ships in any package, so the detector tests use
hand-built graphs instead. Their boxes come from the image itself, which is the point: a pipeline that
feeds the wrong pixels, the wrong channel order or the wrong letterbox gets wrong boxes or classes.

squares_detect.onnx  images [N,3,640,640] RGB/255 -> output0 [N, 4+2, 8400]
    Class 0 `person` = pure red squares, class 1 `equipment` = pure blue squares, on a grey (R=G=B)
    background. The "redness" of a pixel is relu(R - max(G, B)); on a grey background it is linear in
    the blend factor of an anti-aliased or resized edge, so the mass of a square survives resizing.
    For every anchor (strides 8/16/32, grids 80/40/20, in ultralytics' order) a window of 4 strides
    centred on the anchor gives, per class, the mass A, and the coordinate-weighted sums Sx, Sy
    (average pools of the masks times the pixel-centre coordinates, summed from 4×4-pixel cells). The box is the centroid
    (Sx/A, Sy/A) with side sqrt(A). The score is (A / A_outer)^8 · min(A / 16, 1), where A_outer is
    the mass in a window one stride larger on every side: close to 1 only when the square lies wholly
    inside the inner window, so every anchor that scores high gives the same box and NMS keeps one.
    The box belongs to the class with more mass in the window; the other class scores 0 there.
squares_pose.onnx    the same with class `person` only, in the YOLOv8-pose layout [N, 4+1+51, 8400]:
    17 keypoints spread over the box (COCO order) with both ankles at the bottom corners, so the
    ankle midpoint is the square's bottom centre; keypoint confidence = the box score.
yolo_sized.onnx      a YOLOv8n-shaped conv stack (random weights, ~8 GFLOPs counted as ultralytics
    does, 2 per multiply-add), [1,3,640,640] -> [1,84,8400], for the benchmark only.
reid_tiny.onnx       crop [N,3,256,128] -> [N,24]: the mean colour of each cell of a 4x2 grid.
squares_detect_b2.onnx  squares_detect with a fixed batch of 2 (a static export).
squares_detect_t.onnx   squares_detect with the output transposed to [N, 8400, 6].
"""

import ast
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17
IR_VERSION = 9  # what onnxruntime 1.31 reads for opset 17
SIZE = 640
STRIDES = (8, 16, 32)
DETECT_NAMES = {0: "person", 1: "equipment"}
# COCO-17 keypoints as offsets from the box centre in half-widths / half-heights; 15/16 are the ankles.
POSE_OFFSETS = [
    (0.0, -0.9), (-0.15, -0.95), (0.15, -0.95), (-0.3, -0.9), (0.3, -0.9),  # nose, eyes, ears
    (-0.5, -0.6), (0.5, -0.6), (-0.7, -0.2), (0.7, -0.2), (-0.8, 0.1), (0.8, 0.1),  # shoulders, elbows, wrists
    (-0.3, 0.1), (0.3, 0.1), (-0.5, 0.55), (0.5, 0.55),  # hips, knees
    (-1.0, 1.0), (1.0, 1.0),  # ankles: the bottom corners
]


class Graph:
    """A small builder over onnx.helper: unique names, initializers, nodes."""

    def __init__(self):
        self.nodes, self.inits, self.count = [], [], 0

    def name(self, hint):
        self.count += 1
        return f"{hint}_{self.count}"

    def const(self, value, hint="c"):
        n = self.name(hint)
        self.inits.append(numpy_helper.from_array(np.asarray(value, dtype=np.float32), n))
        return n

    def const_i64(self, value, hint="i"):
        n = self.name(hint)
        self.inits.append(numpy_helper.from_array(np.asarray(value, dtype=np.int64), n))
        return n

    def op(self, op_type, inputs, hint=None, **attrs):
        out = self.name(hint or op_type.lower())
        self.nodes.append(helper.make_node(op_type, inputs, [out], **attrs))
        return out

    def model(self, inputs, outputs, metadata):
        graph = helper.make_graph(self.nodes, "g", inputs, outputs, self.inits)
        m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="sitetwin")
        m.ir_version = IR_VERSION
        for k, v in metadata.items():
            m.metadata_props.append(onnx.StringStringEntryProto(key=k, value=v))
        onnx.checker.check_model(m)
        return m


CELL = 4  # pixels per side of the finest cells: half the smallest stride


def pool_sum(g, x, kernel, stride, pad):
    """Sums of x over kernel×kernel windows (an average pool times the window area)."""
    avg = g.op("AveragePool", [x], kernel_shape=[kernel, kernel], strides=[stride, stride],
               pads=[pad, pad, pad, pad], count_include_pad=1)
    return g.op("Mul", [avg, g.const(float(kernel * kernel))])


def cell_sums(g, mask, xs, ys):
    """mask, mask·x, mask·y summed over 4×4-pixel cells: [N, 3, 160, 160]. Every window below is a
    sum of these cells, so each pixel is read once however large the windows (a direct 192×192
    average pool made this model slower than a YOLOv8n)."""
    stacked = g.op("Concat", [mask, g.op("Mul", [mask, xs]), g.op("Mul", [mask, ys])], axis=1)
    return pool_sum(g, stacked, CELL, CELL, 0)


def flatten_anchors(g, x):
    """[N, C, g, g] -> [N, C, g·g] (row-major, as ultralytics' make_anchors orders the grid)."""
    return g.op("Reshape", [x, g.const_i64([0, 0, -1])])


def class_masks(g, images):
    """Per-class weights relu(own channel - max(other two)): red, blue."""
    r, gr, b = (g.op("Slice", [images, g.const_i64([c]), g.const_i64([c + 1]), g.const_i64([1])]) for c in range(3))
    red = g.op("Relu", [g.op("Sub", [r, g.op("Max", [gr, b])])], "red")
    blue = g.op("Relu", [g.op("Sub", [b, g.op("Max", [r, gr])])], "blue")
    return red, blue


def level_stats(g, cells, stride):
    """(A, Sx, Sy, A_outer) of one class at one stride, each [N, 1, g·g]. The anchor of cell j sits
    at (j + 0.5)·stride; its inner window spans 4 strides from (j − 1.5)·stride, i.e. 8 half-stride
    cells from cell 2j − 3; the outer window 6 strides, 12 half-stride cells from 2j − 5."""
    k = stride // 2 // CELL
    halves = cells if k == 1 else pool_sum(g, cells, k, k, 0)
    inner = pool_sum(g, halves, 8, 2, 3)
    outer = pool_sum(g, g.op("Slice", [halves, g.const_i64([0]), g.const_i64([1]), g.const_i64([1])]), 12, 2, 5)
    a, sx, sy = (g.op("Slice", [inner, g.const_i64([c]), g.const_i64([c + 1]), g.const_i64([1])]) for c in range(3))
    return tuple(flatten_anchors(g, t) for t in (a, sx, sy, outer))


def box_and_score(g, stats):
    """Box rows cx, cy, w, h and the containment score from (A, Sx, Sy, A_outer)."""
    a, sx, sy, a_out = stats
    eps = g.const(1e-6)
    a_safe = g.op("Add", [a, eps])
    cx = g.op("Div", [sx, a_safe])
    cy = g.op("Div", [sy, a_safe])
    side = g.op("Sqrt", [a])
    ratio = g.op("Div", [a, g.op("Add", [a_out, eps])])
    contained = g.op("Pow", [g.op("Min", [ratio, g.const(1.0)]), g.const(8.0)])
    enough = g.op("Min", [g.op("Div", [a, g.const(16.0)]), g.const(1.0)])
    score = g.op("Mul", [contained, enough], "score")
    return [cx, cy, side, side], score


def coordinate_maps(g):
    """Pixel-centre coordinates x + 0.5 (as [1,1,1,640]) and y + 0.5 (as [1,1,640,1])."""
    centres = np.arange(SIZE, dtype=np.float32) + 0.5
    return g.const(centres.reshape(1, 1, 1, SIZE), "xs"), g.const(centres.reshape(1, 1, SIZE, 1), "ys")


def image_input(batch="N"):
    return helper.make_tensor_value_info("images", TensorProto.FLOAT, [batch, 3, SIZE, SIZE])


def squares_detect():
    g = Graph()
    red, blue = class_masks(g, "images")
    xs, ys = coordinate_maps(g)
    cells_r, cells_b = cell_sums(g, red, xs, ys), cell_sums(g, blue, xs, ys)
    per_level = []
    for s in STRIDES:
        stats_r, stats_b = level_stats(g, cells_r, s), level_stats(g, cells_b, s)
        box_r, score_r = box_and_score(g, stats_r)
        box_b, score_b = box_and_score(g, stats_b)
        # The box of the class with more mass in the window; the other class scores 0 there.
        red_wins = g.op("GreaterOrEqual", [stats_r[0], stats_b[0]])
        box = [g.op("Where", [red_wins, br, bb]) for br, bb in zip(box_r, box_b)]
        zero = g.const(0.0)
        sr = g.op("Where", [red_wins, score_r, zero])
        sb = g.op("Where", [red_wins, zero, score_b])
        per_level.append(g.op("Concat", box + [sr, sb], axis=1))
    g.op("Concat", per_level, axis=2)
    g.nodes[-1].output[0] = "output0"
    outputs = [helper.make_tensor_value_info("output0", TensorProto.FLOAT, ["N", 6, 8400])]
    meta = {"names": str(DETECT_NAMES), "task": "detect", "stride": "32", "imgsz": "[640, 640]"}
    return g.model([image_input()], outputs, meta)


def squares_pose():
    g = Graph()
    red, _ = class_masks(g, "images")
    xs, ys = coordinate_maps(g)
    cells = cell_sums(g, red, xs, ys)
    per_level = []
    for s in STRIDES:
        (cx, cy, w, h), score = box_and_score(g, level_stats(g, cells, s))
        half = g.op("Mul", [w, g.const(0.5)])
        rows = [cx, cy, w, h, score]
        for ox, oy in POSE_OFFSETS:
            rows.append(g.op("Add", [cx, g.op("Mul", [half, g.const(ox)])]))
            rows.append(g.op("Add", [cy, g.op("Mul", [half, g.const(oy)])]))
            rows.append(score)
        per_level.append(g.op("Concat", rows, axis=1))
    g.op("Concat", per_level, axis=2)
    g.nodes[-1].output[0] = "output0"
    outputs = [helper.make_tensor_value_info("output0", TensorProto.FLOAT, ["N", 56, 8400])]
    meta = {"names": str({0: "person"}), "task": "pose", "kpt_shape": "[17, 3]", "stride": "32", "imgsz": "[640, 640]"}
    return g.model([image_input()], outputs, meta)


class Conv:
    """Counts multiply-adds while building conv + SiLU layers with random weights."""

    def __init__(self, g, rng):
        self.g, self.rng, self.macs = g, rng, 0

    def __call__(self, x, cin, cout, size, k=3, s=1, act=True):
        w = self.rng.normal(0, np.sqrt(2.0 / (cin * k * k)), (cout, cin, k, k)).astype(np.float32)
        b = np.zeros(cout, np.float32)
        y = self.g.op("Conv", [x, self.g.const(w, "w"), self.g.const(b, "b")], kernel_shape=[k, k], strides=[s, s],
                      pads=[k // 2] * 4)
        out = size // s
        self.macs += cout * cin * k * k * out * out
        if act:
            y = self.g.op("Mul", [y, self.g.op("Sigmoid", [y])], "silu")
        return y, out


def yolo_sized():
    """A YOLOv8n-like stack: stem, strided stages with residual 3×3 blocks, three heads of 84 rows."""
    g, rng = Graph(), np.random.default_rng(8)
    conv = Conv(g, rng)
    x, size = conv("images", 3, 16, SIZE, s=2)
    feats = []
    cin = 16
    for cout, blocks in [(32, 5), (64, 7), (128, 6), (256, 2)]:
        x, size = conv(x, cin, cout, size, s=2)
        for _ in range(blocks):
            y, _ = conv(x, cout, cout // 2, size, k=1)
            y, _ = conv(y, cout // 2, cout // 2, size)
            y, _ = conv(y, cout // 2, cout, size, k=1)
            x = g.op("Add", [x, y])
        cin = cout
        if size <= 80:
            feats.append((x, cout, size))
    heads = []
    for f, c, size in feats:
        box, _ = conv(f, c, 64, size)
        box, _ = conv(box, 64, 64, size)
        box, _ = conv(box, 64, 4, size, k=1, act=False)
        cls, _ = conv(f, c, 80, size)
        cls, _ = conv(cls, 80, 80, size)
        cls, _ = conv(cls, 80, 80, size, k=1, act=False)
        # A strong negative bias: random weights would otherwise score half of all anchors above 0.25.
        cls = g.op("Sigmoid", [g.op("Add", [cls, g.const(-6.0)])])
        box = g.op("Mul", [g.op("Sigmoid", [box]), g.const(float(SIZE))])
        heads.append(g.op("Reshape", [g.op("Concat", [box, cls], axis=1), g.const_i64([0, 84, -1])]))
    g.op("Concat", heads, axis=2)
    g.nodes[-1].output[0] = "output0"
    outputs = [helper.make_tensor_value_info("output0", TensorProto.FLOAT, ["N", 84, 8400])]
    names = {i: f"class{i}" for i in range(80)}
    names[0] = "person"
    model = g.model([image_input()], outputs, {"names": str(names), "task": "detect"})
    return model, 2 * conv.macs / 1e9


def reid_tiny():
    g = Graph()
    cells = g.op("AveragePool", ["images"], kernel_shape=[64, 64], strides=[64, 64])
    g.op("Flatten", [cells], axis=1)
    g.nodes[-1].output[0] = "embedding"
    inputs = [helper.make_tensor_value_info("images", TensorProto.FLOAT, ["N", 3, 256, 128])]
    outputs = [helper.make_tensor_value_info("embedding", TensorProto.FLOAT, ["N", 24])]
    return g.model(inputs, outputs, {})


def fixed_batch(model, n):
    """The same graph with its batch axis fixed at n, as a static export has it."""
    for value in list(model.graph.input) + list(model.graph.output):
        value.type.tensor_type.shape.dim[0].dim_value = n
    onnx.checker.check_model(model)
    return model


def transposed(model):
    """The same graph with its output as [N, anchors, channels]."""
    out = model.graph.output[0]
    model.graph.node[-1].output[0] = "channels_first"
    model.graph.node.append(helper.make_node("Transpose", ["channels_first"], [out.name], perm=[0, 2, 1]))
    dims = out.type.tensor_type.shape.dim
    channels, anchors = dims[1].dim_value, dims[2].dim_value
    dims[1].dim_value, dims[2].dim_value = anchors, channels
    onnx.checker.check_model(model)
    return model


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: make_test_models.py OUTDIR")
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    onnx.save(squares_detect(), os.path.join(out, "squares_detect.onnx"))
    onnx.save(fixed_batch(squares_detect(), 2), os.path.join(out, "squares_detect_b2.onnx"))
    onnx.save(transposed(squares_detect()), os.path.join(out, "squares_detect_t.onnx"))
    onnx.save(squares_pose(), os.path.join(out, "squares_pose.onnx"))
    sized, gflops = yolo_sized()
    onnx.save(sized, os.path.join(out, "yolo_sized.onnx"))
    onnx.save(reid_tiny(), os.path.join(out, "reid_tiny.onnx"))
    assert ast.literal_eval(str(DETECT_NAMES)) == DETECT_NAMES
    print(f"models in {out}; yolo_sized.onnx {gflops:.2f} GFLOPs")


if __name__ == "__main__":
    main()
