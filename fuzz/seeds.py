#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpora under fuzz/corpus/<target>/ (git-ignored).

Seeds are cut from the real recordings in ../shared/data at run time (never copied into the
repository), in the shape each target reads: files joined by the separator line of
fuzz_targets/common.rs, then a spec query. npz, qcat and putany have no shared recording, so
their seeds are written here in the documented layout. The `model` seeds are real models that
`touchstone train` fits on BasicMotions for one epoch (pass the binary with --touchstone).

    python3 fuzz/seeds.py [--shared ../shared/data] [--touchstone target/release/touchstone]
"""
import argparse, io, json, os, pickle, shutil, struct, subprocess, tempfile, zipfile
from pathlib import Path

SEP = b"\n%%touchstone-fuzz-file%%\n"
HERE = Path(__file__).resolve().parent


def head_lines(path, n):
    with open(path, "rb") as f:
        return b"".join(f.readline() for _ in range(n))


def write(target, name, *parts):
    d = HERE / "corpus" / target
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_bytes(SEP.join(parts))


def npy(array_bytes, descr, shape):
    header = "{'descr': '%s', 'fortran_order': False, 'shape': %s, }" % (descr, repr(tuple(shape)))
    header = header.encode() + b" " * ((64 - (len(header) + 11) % 64) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header + array_bytes


def npz(members):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name, data in members.items():
            z.writestr(name + ".npy", data)
    return buf.getvalue()


def ts_seeds(shared):
    for name, cases in [("BasicMotions", 4), ("GunPoint", 6), ("JapaneseVowels", 6), ("Covid3Month", 6), ("ItalyPowerDemand", 8)]:
        for part in ["TRAIN", "TEST"]:
            p = shared / name / f"{name}_{part}.ts"
            if not p.exists():
                continue
            lines = p.read_bytes().split(b"\n")
            data_at = next(i for i, l in enumerate(lines) if l.strip().lower() == b"@data")
            write("ts", f"{name}_{part}", b"\n".join(lines[: data_at + 1 + cases]) + b"\n", b"")
    write("ts", "inline", b"@problemName t\n@classLabel true a b\n@data\n1,2,3:4,5,6:a\n6,5,4:3,2,1:b\n", b"modalities=x:0-0,y:1-1")


def npz_seeds():
    n, t, c = 4, 5, 3
    x = struct.pack("<%df" % (n * t * c), *[float(i % 7) - 3 for i in range(n * t * c)])
    y = struct.pack("<4q", 0, 1, 0, 1)
    groups = struct.pack("<4q", 0, 0, 1, 1)
    split = struct.pack("<4q", 0, 0, 0, 1)
    toml = b'name = "seed"\ntask = "classification"\nchannels = ["a", "b", "c"]\nclasses = ["grass", "sand"]\n[[modalities]]\nname = "m"\nchannels = ["a", "b"]\n[[modalities]]\nname = "n"\nchannels = [2]\n'
    arrays = {"x": npy(x, "<f4", (n, t, c)), "y": npy(y, "<i8", (n,)), "groups": npy(groups, "<i8", (n,)), "split": npy(split, "<i8", (n,))}
    write("npz", "classification", npz(arrays), toml, b"")
    yr = struct.pack("<4d", 0.5, 1.5, 2.5, 3.5)
    write("npz", "regression", npz({"x": arrays["x"], "y": npy(yr, "<f8", (n,))}), b'task = "regression"\n', b"")
    ym = struct.pack("<8q", 1, 0, 0, 1, 1, 1, 0, 0)
    write("npz", "multilabel", npz({"x": arrays["x"], "y": npy(ym, "<i8", (n, 2))}), b'task = "multilabel"\nclasses = ["hard", "rough"]\n', b"")
    lengths = struct.pack("<4q", 5, 3, 4, 5)
    write("npz", "lengths", npz({"x": arrays["x"], "y": arrays["y"], "lengths": npy(lengths, "<i8", (n,))}), b"", b"select=&modalities=p:0-1,q:2-2")


def vulpi_seeds(shared):
    root = shared / "vulpi_terrain"
    for cls, run, imu_rows, pro_rows, q in [("CONCRETE", 1, 300, 100, b""), ("DIRT_ROAD", 2, 130, 45, b"partition=2&window=1&stride=0.5"), ("PLOUGHED", 3, 60, 20, b"partition=1&window=0.5&stride=0.25&rates=native")]:
        imu, pro = root / cls / f"imu_{run}.csv", root / cls / f"pro_{run}.csv"
        if imu.exists():
            write("vulpi", f"{cls}_{run}", head_lines(imu, imu_rows), head_lines(pro, pro_rows), q)


def short_bag(bag, seconds, compression, chunk_size):
    """The first `seconds` of a real bag, rewritten with the same schemas, channels and CDR
    messages: a 430 KB seed keeps libFuzzer near 2 executions per second, a few KB near 100."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=chunk_size, compression=getattr(CompressionType, compression))
    w.start(profile="ros2", library="touchstone fuzz/seeds.py")
    schemas, channels = {}, {}
    with open(bag, "rb") as f:
        reader = make_reader(f)
        start = None
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            start = message.log_time if start is None else start
            if message.log_time - start > seconds * 1e9:
                break
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata)
            w.add_message(channels[channel.id], message.log_time, message.data, message.publish_time, message.sequence)
    w.finish()
    return buf.getvalue()


def rosbag_seeds(shared):
    bag = shared / "vulpi_bags" / "CONCRETE" / "run_1" / "run_1.mcap"
    if not bag.exists():
        return
    try:
        import mcap  # noqa: F401  (PyPI `mcap`; .ci/run's .venv-ci has it)
    except ImportError:
        print("rosbag: no `mcap` Python package, so the seeds are the whole 430 KB bag (slow to fuzz)")
        write("rosbag", "concrete_run_1", bag.read_bytes(), b"partition=2&window=1&stride=0.5")
        return
    write("rosbag", "concrete_short", short_bag(bag, 2.5, "NONE", 4096), b"partition=2&window=1&stride=0.5")
    write("rosbag", "concrete_short_zstd", short_bag(bag, 1.2, "ZSTD", 2048), b"partition=1&window=0.5&stride=0.25")
    write("rosbag", "concrete_short_native", short_bag(bag, 1.2, "LZ4", 1 << 20), b"rates=native&clock=receive&topics=/imu/data,/wheels/joint_states&partition=1&window=0.5")


def icub_seeds(shared):
    d = shared / "icub_grasp" / "iCubGraspDataset"
    for name in ["blue_bear_1.txt", "blue_bear_10.txt"]:
        if (d / name).exists():
            write("icub", name, head_lines(d / name, 1 + 7 * 6), b"")


def bigs2_seeds(shared):
    d = shared / "bigs_v2"
    for palm in ["down", "45"]:
        tr, te = d / f"bts3v2_palm_{palm}.csv", d / f"bts3v2_palm_{palm}_test.csv"
        if tr.exists():
            write("bigs2", palm, head_lines(tr, 12), head_lines(te, 6), b"label=object" if palm == "45" else b"")


def qcat_seeds():
    force = [f"{leg}_{a} (N)" for leg in ["FL", "FR", "BL", "BR"] for a in "xyz"]
    raw = io.StringIO()
    raw.write(",".join(["time (ms)", "a", "b", "eval_id"] + force) + "\n")
    for trial in range(2):
        for i in range(16):
            raw.write(",".join([str(trial * 1000 + i * 10), "0", "0", str(trial)] + [f"{(i * 7 + j) % 11 - 5}.5" for j in range(12)]) + "\n")
    imu = io.StringIO()
    cols = ["ang_vel_x", "ang_vel_y", "ang_vel_z", "lin_acc_x", "lin_acc_y", "lin_acc_z"]
    imu.write(",".join(["time (ms)", "x", "y", "eval_id"] + cols) + "\n")
    for trial in range(2):
        for i in range(8):
            imu.write(",".join([str(trial * 1000 + i * 20), "0", "0", str(trial)] + [f"0.{(i + j) % 9}" for j in range(6)]) + "\n")
    write("qcat", "two_trials", raw.getvalue().encode(), imu.getvalue().encode(), b"steps=4")
    write("qcat", "no_imu", raw.getvalue().encode(), b"", b"imu=false&steps=2")


def putany_seeds():
    def part(n, label0):
        return [{"signal": [[float((i * 6 + j) % 5) for j in range(6)] for i in range(8)], "label": (label0 + k) % 3, "friction": 0.5} for k in range(n)]
    data = {"train": part(4, 0), "val": part(2, 1), "test": part(3, 2), "classes_weights": [1.0, 1.0, 1.0]}
    for proto in [2, 4]:
        write("putany", f"lists_p{proto}", pickle.dumps(data, protocol=proto))


def model_seeds(shared, touchstone):
    ts = shared / "BasicMotions"
    if not touchstone or not Path(touchstone).exists() or not ts.exists():
        print("model seeds skipped: pass --touchstone target/release/touchstone")
        return
    lines = (ts / "BasicMotions_TEST.ts").read_text().split("\n")
    case = lines[next(i for i, l in enumerate(lines) if l.strip().lower() == "@data") + 1]
    dims = [d.split(",") for d in case.split(":")[:-1]]
    sample = "dim_0,dim_1,dim_2,dim_3,dim_4,dim_5\n" + "".join(",".join(d[t] for d in dims) + "\n" for t in range(len(dims[0])))
    work = Path(tempfile.mkdtemp())
    try:
        for model in ["haptr-light", "haptr2-light", "tcn-light"]:
            out = work / model
            subprocess.run([touchstone, "train", "--data", f"ts:{ts}", "--model", model, "--epochs", "1", "--seed", "1", "--out", str(out)], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            manifest = json.loads((out / "model.json").read_text())
            manifest["history"] = manifest["history"][:1]
            weights = (out / "model.bpk").read_bytes()
            write("model", model, json.dumps(manifest).encode(), weights, sample.encode())
            manifest.pop("weights_sha256", None)
            write("model", model + "-unchecked", json.dumps(manifest).encode(), weights, sample.encode())
    finally:
        shutil.rmtree(work)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=str(HERE.parent.parent / "shared" / "data"))
    ap.add_argument("--touchstone", default=str(HERE.parent / "target" / "release" / "touchstone"))
    a = ap.parse_args()
    shared = Path(a.shared)
    # Seeds are (over)written by name; what the fuzzers added to a corpus stays.
    ts_seeds(shared); npz_seeds(); vulpi_seeds(shared); rosbag_seeds(shared); icub_seeds(shared); bigs2_seeds(shared); qcat_seeds(); putany_seeds()
    model_seeds(shared, a.touchstone)
    for d in sorted((HERE / "corpus").iterdir()):
        print(f"{d.name}: {len(list(d.iterdir()))} seeds")


if __name__ == "__main__":
    main()
