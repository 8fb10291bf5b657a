"""A reference beside the sequence MNN: a scikit-learn MLP on exactly the MNN's inputs and windows.

It is trained on the same training tracks as a sequence-MNN weights file (the flattened feature
sequence, standardised as the network's, targets the displacement beyond constant velocity at
the same knots) and scored on the same held-out windows; the RMSE table prints CV, the ridge
stored in the weights, the MNN and the MLP, each as a ratio to CV, and the gap MNN / MLP.

scikit-learn is not a roguesim dependency; install it for this script only:

    pip install scikit-learn

Run (synthetic: a training dataset and held-out episodes; NGSIM: the weights' own split):

    python benchmarks/seq_reference.py --weights synthetic-seq --train-data DIR/large --test-data DIR/heldout
    python benchmarks/seq_reference.py --weights ngsim-seq --ngsim us101-dev.csv
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from roguesim.predictor.baselines import cv_last
from roguesim.predictor.metrics import horizon_steps, rmse_at
from roguesim.predictor.protocol import select_evaluation_tracks
from roguesim.predictor.seqtrain import cv_offsets, feature_windows, interpolate_knots, ridge_predict
from roguesim.predictor.weights_io import load_model
from roguesim.recording import load_recording


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", required=True, help="sequence-MNN weights (format 3)")
    ap.add_argument("--train-data", help="dataset the weights were trained on")
    ap.add_argument("--test-data", help="held-out dataset")
    ap.add_argument("--ngsim", help="NGSIM file (the weights' split decides train and test)")
    ap.add_argument("--hidden", default="256,256", help="MLP layers (256,256)")
    ap.add_argument("--train-stride", type=int, default=0, help="frames between training windows (0.2 s)")
    ap.add_argument(
        "--json", metavar="FILE", help="also write the RMSE of every row (results_tables.py reads it)"
    )
    args = ap.parse_args()
    from sklearn.neural_network import MLPRegressor

    model = load_model(args.weights)
    if args.ngsim:
        rec, _ = load_recording(ngsim=args.ngsim, min_duration=0.0)
        train_names = set(model.provenance.get("train_vehicles", []))
        train = [t for t in rec.tracks if t.vehicle in train_names]
        test, subset = select_evaluation_tracks(model, rec.tracks)  # type: ignore[arg-type]
        test_rec = rec
    else:
        rec, _ = load_recording(data=args.train_data)
        test_rec, _ = load_recording(data=args.test_data)
        train, test, subset = rec.tracks, test_rec.tracks, "held-out dataset"
    stride = args.train_stride or max(1, round(0.2 / model.dt))
    tw = feature_windows(rec, train, model.features, stride)
    ew = feature_windows(test_rec, test, model.features)
    y = cv_offsets(tw.windows, model.knots) / model.y_scale
    X = ((tw.seq - model.x_mean) / model.x_scale).reshape(len(tw), -1)
    Xe = ((ew.seq - model.x_mean) / model.x_scale).reshape(len(ew), -1)
    started = time.perf_counter()
    mlp = MLPRegressor(
        hidden_layer_sizes=tuple(int(h) for h in args.hidden.split(",")),
        early_stopping=True,
        max_iter=200,
        random_state=0,
        batch_size=512,
    )
    mlp.fit(X, y.reshape(len(X), -1))
    seconds = time.perf_counter() - started
    w = ew.windows
    steps = w.future.shape[1]
    last = w.history[:, -1]
    u = last - w.history[:, -2]
    k = np.arange(1, steps + 1, dtype=np.float64)[None, :, None]
    off = mlp.predict(Xe).reshape(len(Xe), len(model.knots), 2) * model.y_scale
    preds = {
        "cv": cv_last(w.history, steps, w.dt),
        "ridge (same inputs)": ridge_predict(model, ew, steps),
        "sequence MNN": model.predict(ew.seq, last, u, steps)["positions"],
        "MLP reference": last[:, None] + k * u[:, None] + interpolate_knots(off, model.knots, steps),
    }
    ks = horizon_steps(w.dt)
    cv = rmse_at(preds["cv"], w.future, ks)
    print(f"{len(w)} windows ({subset}); MLP {args.hidden} trained in {seconds:.0f} s on {len(tw)} windows")
    print(
        f"{'predictor':<22}"
        + "".join(f"{h:>7}" for h in ("1 s", "2 s", "3 s", "4 s", "5 s"))
        + "   x CV at 1..5 s"
    )
    r = {}
    for name, p in preds.items():
        r[name] = rmse_at(p, w.future, ks)
        ratio = " ".join(f"{v:.3f}" for v in r[name] / cv)
        print(f"{name:<22}" + "".join(f"{v:7.2f}" for v in r[name]) + f"   {ratio}")
    gap = r["sequence MNN"] / r["MLP reference"]
    print(f"{'gap MNN / MLP':<22}" + "".join(f"{v:7.3f}" for v in gap))
    if args.json:
        import json

        out = {name: v.tolist() for name, v in r.items()}
        out.update(windows=len(w), mlp=args.hidden, seconds=round(seconds, 1))
        with open(args.json, "w") as fh:
            json.dump(out, fh)


if __name__ == "__main__":
    main()
