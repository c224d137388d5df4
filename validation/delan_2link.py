"""Kinematics-free identification on the Deep Lagrangian Networks 2-link benchmark.

Data: ../shared/data/delan_2link_characters.csv.gz (20 simulated handwriting trajectories, noise-free,
with the exact split tau = tau_inertial + tau_coriolis + tau_gravity and M).  As in Lutter et al.
(ICLR 2019): train on 17 characters, test on 'e', 'q', 'v'.  Printed side by side with DeLaN's
published torque MSE 4.327e-4.

Run:  python validation/delan_2link.py --write   (rewrites validation/results/delan_2link.md; --quick: two
      fits only; --data-dir DIR or $MFID_DATA_DIR for the shared data)
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from mfid.identification import identify
from mfid.io import read_dataset
from mfid.models import ExtrapolationWarning

from _common import add_output_arguments, markdown_table, output_name, parse_args, shared, write_result

DELAN_TORQUE_MSE = 4.327e-4  # published, 2-DoF, trained on 17 characters, tested on e, q, v
TEST = ("e", "q", "v")


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_output_arguments(parser, data=True)
    args = parse_args(parser, argv)
    ds = read_dataset(shared("delan_2link_characters.csv.gz"))
    frame = ds.frame
    test_rows = frame["trajectory"].isin(TEST).to_numpy()
    train, test = ds.select(~test_rows), ds.select(test_rows)
    q, qd, qdd, tau = test.q, test.qd, test.qdd, test.tau
    truth = {c: test.frame[[f"tau_{c}_1", f"tau_{c}_2"]].to_numpy() for c in ("inertial", "coriolis", "gravity")}
    M_true = test.frame[["M_11", "M_12", "M_22"]].to_numpy()
    rows = []
    fits = [("batch", "trig:2"), ("rls", "trig:2"), ("batch", "linear"), ("rls", "linear")]
    for method, basis in ([fits[0], fits[3]] if args.quick else fits):
        t0 = time.perf_counter()
        model = identify(train, method, basis=basis)
        fit_s = time.perf_counter() - t0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ExtrapolationWarning)
            M = model.mass_matrix(q)
            C = model.coriolis_matrix(q, qd)
            G = model.gravity(q)
            t0 = time.perf_counter()
            pred = model.inverse_dynamics(q, qd, qdd)
            predict_s = (time.perf_counter() - t0) / q.shape[0]
        parts = {"inertial": np.einsum("nij,nj->ni", M, qdd), "coriolis": np.einsum("nij,nj->ni", C, qd),
                 "gravity": G}
        mse = lambda a, b: float(np.mean((a - b) ** 2))  # noqa: E731
        rows.append([f"mfid {method} {basis}", model.regressor.p, mse(pred, tau),
                     mse(parts["inertial"], truth["inertial"]), mse(parts["coriolis"], truth["coriolis"]),
                     mse(parts["gravity"], truth["gravity"]),
                     mse(np.stack([M[:, 0, 0], M[:, 0, 1], M[:, 1, 1]], -1), M_true), fit_s, 1e6 * predict_s])
    rows.append(["DeLaN (published)", "-", DELAN_TORQUE_MSE, "-", "-", "-", "-", "-", "~670 (1.5 kHz)"])
    header = ["model", "parameters", "torque MSE", "inertial MSE", "Coriolis MSE", "gravity MSE", "M entries MSE",
              "fit [s]", "predict [us/sample]"]
    text = "\n".join([
        "# DeLaN 2-link benchmark: train on 17 characters, test on e, q, v",
        "",
        f"Test samples: {q.shape[0]}; training samples: {train.N}. MSE over samples and both joints "
        "[N^2 m^2]; M entries MSE over M_11, M_12, M_22 [kg^2 m^4].",
        "",
        markdown_table(header, rows),
        "",
        f"Reproduce: `python validation/delan_2link.py{' --quick' if args.quick else ''}`.",
    ])
    print(text)
    print(f"\nwrote {write_result(output_name('delan_2link', args.quick), text, args.out)}")
    return text


if __name__ == "__main__":
    main()
