#!/usr/bin/env python3
"""NumPy/OpenCV reference of the YOLO pre- and post-processing the Rust detector implements.

Usage: scripts/.venv-onnx/bin/python scripts/yolo_reference.py JOB.json  (prints JSON on stdout)

JOB: {"model": path, "conf": 0.25, "iou": 0.7, "max_det": 300, "classes": null | [names],
      "frames": [{"rgb": path of raw RGB bytes, "width": w, "height": h, "letterbox_out": optional path}]}
Output: {"names": {...}, "frames": [[{"bbox": [x1,y1,x2,y2], "score": s, "class": name,
         "keypoints": [[u,v,c], ...] (pose only)}, ...], ...]}

Written from ultralytics 8.3's code paths, not imported from it (ultralytics pulls in torch):
- LetterBox (data/augment.py), as predict uses it for an ONNX model (auto=False, scaleup=True,
  center=True): r = min(640/h, 640/w); new size round(w·r), round(h·r) (Python's round, ties to
  even); cv2.resize INTER_LINEAR when the size changes; padding top/left = round(d/2 - 0.1),
  bottom/right = round(d/2 + 0.1), value 114; then RGB, CHW, /255. Frames here are RGB already (the
  Rust side takes RGB), so the BGR->RGB flip ultralytics does after its BGR letterbox is not needed.
- non_max_suppression (utils/nms.py): candidates whose best class score > conf; per candidate the
  best class only (multi_label=False); class filter after that; sort by score descending (here a
  stable sort, so ties keep anchor order, as the Rust side does); class-aware greedy NMS, suppressing
  IoU > iou; at most max_det kept.
- scale_boxes / scale_coords (utils/ops.py): subtract the integer pad, divide by the gain r, clip to
  [0, w] x [0, h].
`letterbox_out` writes the letterboxed uint8 RGB image, so the Rust letterbox can be compared byte for byte.
"""

import ast
import json
import sys

import cv2
import numpy as np
import onnxruntime as ort

SIZE = 640


def letterbox(img):
    h, w = img.shape[:2]
    r = min(SIZE / h, SIZE / w)
    new_w, new_h = int(round(w * r)), int(round(h * r))
    dw, dh = (SIZE - new_w) / 2, (SIZE - new_h) / 2
    if (w, h) != (new_w, new_h):
        img = cv2.resize(img, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    top, bottom = int(round(dh - 0.1)), int(round(dh + 0.1))
    left, right = int(round(dw - 0.1)), int(round(dw + 0.1))
    img = cv2.copyMakeBorder(img, top, bottom, left, right, cv2.BORDER_CONSTANT, value=(114, 114, 114))
    return img, r, left, top


def iou_one_to_many(box, boxes):
    x1 = np.maximum(box[0], boxes[:, 0])
    y1 = np.maximum(box[1], boxes[:, 1])
    x2 = np.minimum(box[2], boxes[:, 2])
    y2 = np.minimum(box[3], boxes[:, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area = lambda b: (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])
    union = area(box) + area(boxes) - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0)


def nms(boxes, scores, classes, iou_thres):
    order = np.argsort(-scores, kind="stable")
    keep = []
    suppressed = np.zeros(len(order), bool)
    for pos, i in enumerate(order):
        if suppressed[pos]:
            continue
        keep.append(i)
        rest = order[pos + 1:]
        over = (iou_one_to_many(boxes[i], boxes[rest]) > iou_thres) & (classes[rest] == classes[i])
        suppressed[pos + 1:] |= over
    return np.array(keep, dtype=np.int64)


def postprocess(pred, nc, nkpt, conf, iou, max_det, allowed, r, left, top, w, h):
    """pred: [4+nc+3·nkpt, A] of one image."""
    pred = pred.T
    cls_scores = pred[:, 4:4 + nc]
    best = cls_scores.max(1)
    cand = pred[best > conf]
    score = cand[:, 4:4 + nc].max(1)
    cls = cand[:, 4:4 + nc].argmax(1)
    if allowed is not None:
        sel = np.isin(cls, allowed)
        cand, score, cls = cand[sel], score[sel], cls[sel]
    xywh = cand[:, :4]
    boxes = np.stack([xywh[:, 0] - xywh[:, 2] / 2, xywh[:, 1] - xywh[:, 3] / 2,
                      xywh[:, 0] + xywh[:, 2] / 2, xywh[:, 1] + xywh[:, 3] / 2], 1)
    keep = nms(boxes, score, cls, iou)[:max_det]
    out = []
    for i in keep:
        b = boxes[i].astype(np.float64)
        b[[0, 2]] = np.clip((b[[0, 2]] - left) / r, 0, w)
        b[[1, 3]] = np.clip((b[[1, 3]] - top) / r, 0, h)
        det = {"bbox": b.tolist(), "score": float(score[i]), "class_id": int(cls[i])}
        if nkpt:
            k = cand[i, 4 + nc:].reshape(nkpt, 3).astype(np.float64)
            k[:, 0] = np.clip((k[:, 0] - left) / r, 0, w)
            k[:, 1] = np.clip((k[:, 1] - top) / r, 0, h)
            det["keypoints"] = k.tolist()
        out.append(det)
    return out


def main():
    job = json.load(open(sys.argv[1]))
    session = ort.InferenceSession(job["model"], providers=["CPUExecutionProvider"])
    meta = session.get_modelmeta().custom_metadata_map
    names = {int(k): v for k, v in ast.literal_eval(meta["names"]).items()}
    channels = session.get_outputs()[0].shape[1]
    nkpt = ast.literal_eval(meta["kpt_shape"])[0] if "kpt_shape" in meta else 0
    nc = channels - 4 - 3 * nkpt
    allowed = None
    if job.get("classes") is not None:
        allowed = [i for i, n in names.items() if n in job["classes"]]
    frames = []
    for f in job["frames"]:
        w, h = f["width"], f["height"]
        img = np.fromfile(f["rgb"], dtype=np.uint8).reshape(h, w, 3)
        boxed, r, left, top = letterbox(img)
        if f.get("letterbox_out"):
            boxed.tofile(f["letterbox_out"])
        x = boxed.transpose(2, 0, 1)[None].astype(np.float32) / 255.0
        pred = session.run(None, {session.get_inputs()[0].name: x})[0][0]
        dets = postprocess(pred, nc, nkpt, job.get("conf", 0.25), job.get("iou", 0.7), job.get("max_det", 300),
                           allowed, r, left, top, w, h)
        for d in dets:
            d["class"] = names[d.pop("class_id")]
        frames.append(dets)
    json.dump({"names": {str(k): v for k, v in names.items()}, "frames": frames}, sys.stdout)


if __name__ == "__main__":
    main()
