#!/usr/bin/env python3
"""Probe: the hostile-input rerun of issue 11, against a release binary.

Drives `recede` with seeded mutations of the shipped scenario TOML files,
drop-study TOML files, wind CSV files and a recorded QP sequence (JSON),
plus hand-made cases (the ones issue 11 listed: huge sizes, tiny steps,
paths as names, non-finite flags, an SVD-hostile sample time, interrupts,
a corrupt results.json, infeasible QPs). Every case runs in its own
sandbox directory under --work, with an address-space cap (`ulimit -v`,
--vmem-gb) and a wall-clock timeout (--timeout), two at a time.

    python3 fuzz/probes/hostile.py target/release/recede [--seed 11]
        [--scenario 300] [--study 200] [--wind 200] [--qp 200]
        [--timeout 20] [--vmem-gb 4] [--jobs 2] [--work /tmp/recede-probe]

Each case is classified:
  ok        exit 0
  error     exit 1 with an `error:` message (a typed error)
  panic     "panicked at" on stderr
  abort     killed by a signal (SIGABRT: "memory allocation failed", ...)
  hang      still running at --timeout (killed with its process group)
  escape    a file appeared outside the case's --out directory
and for typed errors of file inputs, whether the message names the file
and never says "line 0". For QP sequences the written --solutions are
checked independently: every vector marked "solved" must satisfy its
bounds and rows (1e-6 relative); any that does not is a "false solution".
The figures are printed per category at the end (and written as JSON to
--work/summary.json). Standard library only.
"""
import argparse
import json
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

ap = argparse.ArgumentParser()
ap.add_argument("binary")
ap.add_argument("--seed", type=int, default=11)
ap.add_argument("--scenario", type=int, default=300)
ap.add_argument("--study", type=int, default=200)
ap.add_argument("--wind", type=int, default=200)
ap.add_argument("--qp", type=int, default=200)
ap.add_argument("--timeout", type=float, default=20.0)
ap.add_argument("--vmem-gb", type=float, default=4.0)
ap.add_argument("--jobs", type=int, default=2)
ap.add_argument("--work", default="/tmp/recede-probe")
ap.add_argument("--repo", default=os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))))
ap.add_argument("--keep", action="store_true", help="keep the case directories")
A = ap.parse_args()
BIN = os.path.abspath(A.binary)
REPO = A.repo
rng = random.Random(A.seed)

if os.path.exists(A.work):
    shutil.rmtree(A.work)
os.makedirs(A.work)
ESCAPES = os.path.join(A.work, "escape-target")  # where absolute-path names point
os.makedirs(ESCAPES)


def limit():
    cap = int(A.vmem_gb * (1 << 30))
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def snapshot(root):
    out = set()
    for d, _, files in os.walk(root):
        for f in files:
            out.add(os.path.relpath(os.path.join(d, f), root))
    return out


def execute(args, cwd, timeout=None, signal_after=None):
    """Runs the binary; returns (rc or None on timeout, stdout, stderr, secs)."""
    t0 = time.time()
    p = subprocess.Popen([BIN] + args, cwd=cwd, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, preexec_fn=limit,
                         start_new_session=True, text=True, errors="replace")
    if signal_after is not None:
        def later():
            time.sleep(signal_after)
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        threading.Thread(target=later, daemon=True).start()
    try:
        out, err = p.communicate(timeout=timeout or A.timeout)
        rc = p.returncode
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        rc = None
    return rc, out, err, time.time() - t0


def classify(rc, err):
    if rc is None:
        return "hang"
    if "panicked at" in err:
        return "panic"
    if rc < 0 or "memory allocation" in err:
        return "abort"
    if rc == 0:
        return "ok"
    if rc == 1 and "error:" in err:
        return "error"
    return f"exit{rc}"


# ---------------------------------------------------------------- mutations
EXTREMES = ["0", "-1", "1", "1e308", "-1e308", "nan", "inf", "-inf", "1e-300", "5e-324",
            "9223372036854775807", "-9223372036854775808", "4294967296", "2147483648",
            "1e9", "1e6", "1e12", "0.5", "-0.0", "18446744073709551615", "1e400"]
STRINGS = ['"../x"', '"/abs"', '""', '"' + "a" * 300 + '"', '"x\\u0000y"', '"a/b"',
           '"nmpc"', '"linear"', '"pendulum"', '"target"']


def mutate_number(tok):
    r = rng.random()
    if r < 0.6:
        return rng.choice(EXTREMES)
    try:
        v = float(tok)
    except ValueError:
        return rng.choice(EXTREMES)
    k = rng.choice([-12, -6, -3, 3, 6, 9])
    return repr(v * 10.0 ** k)


def tokens(line):
    """Spans of number-like tokens after `=` on a line."""
    import re
    if "=" not in line:
        return []
    start = line.index("=")
    return [(m.start(), m.end()) for m in re.finditer(
        r"-?\d+(\.\d*)?([eE][-+]?\d+)?|\bnan\b|\binf\b", line) if m.start() > start]


def mutate_toml(text, escape_name):
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        if not lines:
            break
        op = rng.random()
        i = rng.randrange(len(lines))
        line = lines[i]
        spans = tokens(line)
        if op < 0.45 and spans:
            a, b = rng.choice(spans)
            lines[i] = line[:a] + mutate_number(line[a:b]) + line[b:]
        elif op < 0.55 and "=" in line:
            k = line.index("=")
            lines[i] = line[:k + 1] + " " + rng.choice(STRINGS + ["[]", "{}", "[1e308]", "true"])
        elif op < 0.62:
            del lines[i]
        elif op < 0.67:
            lines.insert(i, line)
        elif op < 0.72:
            key = rng.choice(["horizon", "dt", "substeps", "duration", "per_circle",
                              "synthetic", "spacing", "look_ahead", "max_steps",
                              "prediction_substeps", "count", "bogus_key"])
            lines.insert(i, f"{key} = {rng.choice(EXTREMES)}")
        elif op < 0.77 and line.startswith("name"):
            lines[i] = f'name = "{escape_name}"'
        elif op < 0.82:
            j = rng.randrange(len(line) + 1)
            lines[i] = line[:j] + rng.choice(["[", "]", "=", "\"", "{", "\x00", "é", "\\"]) + line[j:]
        elif op < 0.85:
            cut = rng.randrange(len(text) + 1)
            return text[:cut]
        else:
            if spans:
                a, b = rng.choice(spans)
                lines[i] = line[:a] + mutate_number(line[a:b]) + line[b:]
    return "\n".join(lines) + "\n"


def mutate_csv(text):
    lines = text.splitlines()
    for _ in range(rng.randint(1, 4)):
        if not lines:
            break
        i = rng.randrange(len(lines))
        op = rng.random()
        cells = lines[i].split(",")
        if op < 0.5 and not lines[i].startswith("#"):
            j = rng.randrange(len(cells))
            cells[j] = rng.choice(EXTREMES + ["", "x", "1,2", " "])
            lines[i] = ",".join(cells)
        elif op < 0.6:
            del lines[i]
        elif op < 0.7:
            lines.insert(i, lines[i])
        elif op < 0.8:
            lines[i] = lines[i][: rng.randrange(len(lines[i]) + 1)]
        elif op < 0.85:
            lines = lines[:i]
        elif op < 0.9:
            lines.insert(i, ",".join(["1e9"] * rng.randint(1, 12)))
        else:
            lines[i] = lines[i] + "," + rng.choice(EXTREMES)
    return "\n".join(lines) + ("\n" if rng.random() < 0.9 else "")


def mutate_json(seq):
    """Structured mutations of an mpc-qp-sequence/v1 object (a deep copy)."""
    s = json.loads(json.dumps(seq))
    big = [0, -1, 1, 2 ** 32, 2 ** 31, 2 ** 63 - 1, 2 ** 64 - 1, 10 ** 9, 3, 1000]
    for _ in range(rng.randint(1, 3)):
        try:
            mutate_json_once(s, big)
        except (KeyError, TypeError, IndexError, AttributeError):
            pass  # an earlier mutation removed what this one edits
    text = json.dumps(s)
    if rng.random() < 0.1:
        text = text[: rng.randrange(len(text) + 1)]
    return text


def mutate_json_once(s, big):
    if True:
        op = rng.random()
        qp = rng.choice(s["qps"]) if s.get("qps") else None
        if op < 0.15:
            key = rng.choice(["H", "A"])
            s[key][rng.choice(["rows", "cols"])] = rng.choice(big)
        elif op < 0.3 and s[rng.choice(["H", "A"])]["data"]:
            m = s[rng.choice(["H", "A"])]
            j = rng.randrange(len(m["data"]))
            m["data"][j] = rng.choice([1e308, -1e308, 0.0, 1e-300, -1.0, 1e12, None, "x"])
        elif op < 0.5 and qp is not None:
            field = rng.choice(["f", "A_lower", "A_upper", "lb", "ub"])
            if qp[field]:
                j = rng.randrange(len(qp[field]))
                qp[field][j] = rng.choice([1e308, -1e308, 0.0, None, 1e9, -1e9, 5.0, -5.0, "nan"])
        elif op < 0.6 and qp is not None:
            # make a QP infeasible on purpose: lower bound above upper of a row
            if qp["A_lower"]:
                j = rng.randrange(len(qp["A_lower"]))
                qp["A_lower"][j] = 1e6
                qp["A_upper"][j] = None
        elif op < 0.7 and qp is not None:
            field = rng.choice(["f", "A_lower", "A_upper", "lb", "ub"])
            qp[field] = qp[field][: rng.randrange(len(qp[field]) + 1)] if rng.random() < 0.5 \
                else qp[field] + [1.0] * rng.randint(1, 3)
        elif op < 0.78:
            key = rng.choice(["format", "H", "A", "qps"])
            s.pop(key, None)
        elif op < 0.85:
            s["format"] = rng.choice(["mpc-qp-sequence/v2", "", 3])
        elif op < 0.92 and s.get("qps"):
            s["qps"] = s["qps"] * rng.choice([0, 2])
        else:
            s["H"]["data"] = [x * -1 if isinstance(x, (int, float)) else x for x in s["H"]["data"]]


def check_solutions(seq_text, sol_path):
    """Number of vectors marked solved that violate their QP's constraints."""
    try:
        seq = json.loads(seq_text)
        sols = json.load(open(sol_path))
        n, m = seq["H"]["rows"], seq["A"]["rows"]
        A = seq["A"]["data"]
    except Exception:
        return 0, 0
    bad = solved = 0
    for r in sols:
        if r.get("status") not in ("solved", "Solved") or r.get("x") is None:
            if r.get("x") is not None:
                bad += 1  # a vector beside a non-solved status
            continue
        solved += 1
        qp = seq["qps"][r["qp"]]
        x = r["x"]
        if any(not isinstance(v, (int, float)) for v in x):
            bad += 1  # a non-finite entry (JSON null) in a "solved" vector
            continue
        scale = 1.0 + max(abs(v) for v in x) if x else 1.0
        tol = 1e-6 * scale
        viol = 0.0
        for j in range(n):
            lo, hi = qp["lb"][j], qp["ub"][j]
            if lo is not None:
                viol = max(viol, lo - x[j])
            if hi is not None:
                viol = max(viol, x[j] - hi)
        for i in range(m):
            ax = sum(A[i * n + j] * x[j] for j in range(n))
            lo, hi = qp["A_lower"][i], qp["A_upper"][i]
            t = tol * (1.0 + sum(abs(A[i * n + j]) for j in range(n)))
            if lo is not None and lo - ax > t:
                viol = max(viol, lo - ax)
            if hi is not None and ax - hi > t:
                viol = max(viol, ax - hi)
        if viol > tol * 10:
            bad += 1
    return bad, solved


# ---------------------------------------------------------------- cases
def sandbox(k):
    d = os.path.join(A.work, f"case{k:05d}")
    os.makedirs(os.path.join(d, "scenarios"))
    os.makedirs(os.path.join(d, "out"))
    os.symlink(os.path.join(REPO, "data"), os.path.join(d, "data"))
    return d


RESULTS = []
LOCK = threading.Lock()


def record(cat, k, d, kind, err, file_name=None, extra=None):
    msg = err.strip().splitlines()[-1] if err.strip() else ""
    row = {"cat": cat, "case": k, "kind": kind, "msg": msg[:300]}
    if kind == "error" and file_name is not None:
        first = next((l for l in err.splitlines() if l.startswith("error:")), "")
        row["names_file"] = file_name in err
        row["line0"] = ":0:" in first or "line 0" in first
    if extra:
        row.update(extra)
    with LOCK:
        RESULTS.append(row)
    if not A.keep and kind in ("ok", "error"):
        shutil.rmtree(d, ignore_errors=True)


def escaped(d, before):
    """Files that appeared in the sandbox outside out/, or in ESCAPES."""
    new = [f for f in snapshot(d) - before if not f.startswith("out" + os.sep)]
    new += ["ESCAPES/" + f for f in snapshot(ESCAPES)]
    return new


def run_file_case(cat, k, name, text, args_of):
    d = sandbox(k)
    path = os.path.join(d, "scenarios", name)
    with open(path, "w", errors="replace") as f:
        f.write(text)
    before = snapshot(d)
    rc, out, err, secs = execute(args_of(path), d)
    kind = classify(rc, err)
    esc = escaped(d, before)
    if esc:
        kind = "escape"
    record(cat, k, d, kind, err, file_name=name, extra={"secs": round(secs, 2),
                                                          "escaped": esc[:3]})


SEEDS = {}
for f in sorted(os.listdir(os.path.join(REPO, "scenarios"))):
    text = open(os.path.join(REPO, "scenarios", f)).read()
    kind = "study" if "[points]" in text or "[winds]" in text else "scenario"
    SEEDS.setdefault(kind, []).append((f, text))
WINDS = sorted(os.listdir(os.path.join(REPO, "data", "winds")))
WINDS = [w for w in WINDS if w.endswith(".csv")]
WIND_STUDY = """name = "wind-probe"
[points]
center = "target"
heading = "target"
per_circle = 2
[winds]
files = ["{file}"]
[lidar]
look_ahead = [100.0]
enabled = [true]
[guidance]
kind = "nmpc"
"""


def scenario_case(k):
    name, text = rng.choice(SEEDS["scenario"])
    esc = rng.choice(["../escaped", os.path.join(ESCAPES, "abs"), "ok-name"])
    t = mutate_toml(text, esc)
    return lambda: run_file_case("scenario TOML", k, name, t,
                                 lambda p: ["run", p, "--out", "out"])


def study_case(k):
    name, text = rng.choice(SEEDS["study"])
    text = text.replace('"../data/winds"', '"../data/winds"')
    t = mutate_toml(text, "../escaped")
    return lambda: run_file_case("study TOML", k, name, t, lambda p: ["check", p])


def wind_case(k):
    w = rng.choice(WINDS)
    t = mutate_csv(open(os.path.join(REPO, "data", "winds", w)).read())

    def go():
        d = sandbox(k)
        with open(os.path.join(d, "scenarios", "w.csv"), "w") as f:
            f.write(t)
        study = os.path.join(d, "scenarios", "study.toml")
        with open(study, "w") as f:
            f.write(WIND_STUDY.format(file="w.csv"))
        rc, out, err, secs = execute(["check", study], d)
        record("wind CSV", k, d, classify(rc, err), err, file_name="w.csv",
               extra={"secs": round(secs, 2)})
    return go


QP_SEQ = None


def qp_case(k):
    t = mutate_json(QP_SEQ)

    def go():
        d = sandbox(k)
        p = os.path.join(d, "seq.json")
        with open(p, "w") as f:
            f.write(t)
        sol = os.path.join(d, "out", "sol.json")
        rc, out, err, secs = execute(["bench", "qp", "--problems", p, "--backend", "builtin",
                                      "--repeat", "1", "--solutions", sol], d)
        kind = classify(rc, err)
        bad, solved = (0, 0)
        if os.path.exists(sol):
            try:
                bad, solved = check_solutions(t, sol)
            except Exception as e:  # a probe bug must not end the run
                bad, solved = 0, 0
                err += f"\nprobe: could not check the solutions: {e!r}"
        if bad:
            kind = "false solution"
        record("QP JSON", k, d, kind, err, file_name="seq.json",
               extra={"secs": round(secs, 2), "solved": solved, "false_solutions": bad})
    return go


# ---------------------------------------------------------------- hand-made
def sub(text, key, value):
    """Sets `key = value` in the first line that assigns `key`, else appends
    it to the table `[table]` named before the dot."""
    import re
    table, _, k = key.rpartition(".")
    lines = text.splitlines()
    cur = ""
    for i, l in enumerate(lines):
        m = re.match(r"\s*\[([^\]]+)\]", l)
        if m:
            cur = m.group(1).strip()
            continue
        if cur == table and re.match(rf"\s*{re.escape(k)}\s*=", l):
            lines[i] = f"{k} = {value}"
            return "\n".join(lines) + "\n"
    if not table:
        return f"{k} = {value}\n" + text
    for i, l in enumerate(lines):
        if l.strip() == f"[{table}]":
            lines.insert(i + 1, f"{k} = {value}")
            return "\n".join(lines) + "\n"
    return text + f"\n[{table}]\n{k} = {value}\n"


def seed_text(name):
    return open(os.path.join(REPO, "scenarios", name)).read()


def hand_cases():
    cases = []
    pl, pc, sw = "pendulum-linear.toml", "pendulum-constrained.toml", "pendulum-swingup.toml"
    pb, heli = "pendulum-linear-basis.toml", "heli-q1.toml"
    for v in ["9223372036854775807", "10000", "100000", "1000000", "1000000000", "0", "-1"]:
        cases.append(("run", pl, sub(seed_text(pl), "controller.horizon", v), f"horizon = {v}"))
    for v in ["10", "20", "40", "100", "1e-300", "nan", "inf", "0"]:
        cases.append(("run", pl, sub(seed_text(pl), "controller.dt", v), f"dt = {v}"))
    for v in ["1e7", "1e12", "nan", "-1", "1e308"]:
        cases.append(("run", pl, sub(seed_text(pl), "simulation.duration", v), f"duration = {v}"))
    for v in ["1000000", "100000000", "0", "4294967296"]:
        cases.append(("run", pl, sub(seed_text(pl), "simulation.substeps", v), f"substeps = {v}"))
    for v in ["100000000", "1000000000000"]:
        cases.append(("run", sw, sub(seed_text(sw), "controller.prediction_substeps", v),
                      f"prediction_substeps = {v}"))
    for v in ["[inf]", "[nan]", "[-1.0]", "[1.0, 2.0]"]:
        cases.append(("run", pl, sub(seed_text(pl), "controller.r", v), f"r = {v}"))
    cases.append(("run", pl, sub(seed_text(pl), "controller.q", "[1e308, 1e308, 1e308, 1e308]"),
                  "q = 1e308"))
    for v in ['"../escaped"', f'"{ESCAPES}/abs"', '"a/b"', '".."', '""', '"x\\u0000"']:
        cases.append(("run", pl, sub(seed_text(pl), "name", v), f"name = {v}"))
    txt = seed_text(pb)
    for v in ["2147483648", "4294967296", "1000000"]:
        import re
        t2 = re.sub(r"(\bcounts?\s*=\s*)\d+", rf"\g<1>{v}", txt)
        if t2 == txt:
            t2 = re.sub(r"(\bn\s*=\s*)\d+", rf"\g<1>{v}", txt)
        cases.append(("run", pb, t2, f"basis count {v}"))
    cases.append(("run", pl, sub(seed_text(pl), "limits.max_steps", "18446744073709551615")
                  .replace("duration = 10.0", "duration = 1e300"), "max_steps raised, duration 1e300"))
    cases.append(("run", pl, sub(seed_text(pl), "limits.max_memory_mib", "1000000000")
                  .replace("horizon = 40", "horizon = 4000000").replace(
                      "control_horizon = 40", "control_horizon = 4000000"),
                  "max_memory raised, horizon 4e6 (the address-space cap must stop it)"))
    # studies
    st = "parafoil-constant.toml"
    for key, v in [("points.per_circle", "9223372036854775807"), ("points.per_circle", "1000000000"),
                   ("guidance.dt", "1e-6"), ("guidance.dt", "nan"), ("lidar.spacing", "1e-9"),
                   ("lidar.look_ahead", "[1e12]"), ("guidance.horizon", "1000000000"),
                   ("winds.synthetic", "1000000000"), ("limits.max_drops", "0"), ("name", '"../x"')]:
        cases.append(("check", st, sub(seed_text(st), key, v), f"study {key} = {v}"))
    lid = "parafoil-lidar-errors.toml"
    for key, v in [("winds.synthetic", "1000000000"), ("winds.synthetic", "9223372036854775807")]:
        cases.append(("check", lid, sub(seed_text(lid), key, v), f"study {key} = {v}"))
    # flags
    flag_cases = [
        (["rt", "scenarios/heli-q1.toml", "--duration", "nan"], "rt --duration nan"),
        (["rt", "scenarios/heli-q1.toml", "--duration", "inf"], "rt --duration inf"),
        (["rt", "scenarios/heli-q1.toml", "--rate", "1e9"], "rt --rate 1e9"),
        (["rt", "scenarios/heli-q1.toml", "--rate", "nan"], "rt --rate nan"),
        (["rt", "scenarios/heli-q1.toml", "--budget", "nan"], "rt --budget nan"),
        (["rt", "scenarios/heli-q1.toml", "--link-timeout", "nan", "--plant", "127.0.0.1:1"],
         "rt --link-timeout nan"),
        (["rt", "scenarios/heli-q1.toml", "--duration", "1e9"], "rt --duration 1e9"),
        (["rt", "scenarios/heli-q1.toml", "--duration", "0.2", "--out", "../escaped-rt"],
         "rt --out ../escaped-rt (a directory: allowed, names inside it)"),
        (["plant", "serve", "helicopter", "--link-timeout", "nan"], "serve --link-timeout nan"),
        (["plant", "serve", "helicopter", "--physics-hz", "inf"], "serve --physics-hz inf"),
        (["plant", "serve", "helicopter", "--idle-exit", "nan"], "serve --idle-exit nan"),
        (["bench", "qp", "--problems", "seq.json", "--repeat", "18446744073709551615"],
         "bench --repeat u64 max"),
    ]
    return cases, flag_cases


def hand_file_case(k, cmd, name, text, label):
    def go():
        d = sandbox(k)
        for f in os.listdir(os.path.join(REPO, "scenarios")):
            shutil.copy(os.path.join(REPO, "scenarios", f), os.path.join(d, "scenarios", f))
        p = os.path.join(d, "scenarios", "case-" + name)
        with open(p, "w") as f:
            f.write(text)
        args = ["run", p, "--out", "out"] if cmd == "run" else ["check", p]
        before = snapshot(d)
        rc, out, err, secs = execute(args, d)
        kind = classify(rc, err)
        esc = escaped(d, before)
        if esc:
            kind = "escape"
        record("hand-made", k, d, kind, err, file_name="case-" + name,
               extra={"label": label, "secs": round(secs, 2), "escaped": esc[:3]})
    return go


def hand_flag_case(k, args, label):
    def go():
        d = sandbox(k)
        for f in os.listdir(os.path.join(REPO, "scenarios")):
            shutil.copy(os.path.join(REPO, "scenarios", f), os.path.join(d, "scenarios", f))
        with open(os.path.join(d, "seq.json"), "w") as f:
            json.dump(QP_SEQ, f)
        before = snapshot(d)
        rc, out, err, secs = execute(args, d, timeout=min(A.timeout, 10))
        kind = classify(rc, err)
        # serve with valid flags waits for a controller: a timeout is expected
        # only for the cases that must have been refused, so keep it as hang.
        esc = [f for f in escaped(d, before) if not f.startswith("..")]
        if any(os.path.exists(os.path.join(A.work, x)) for x in ["escaped-rt"]):
            pass  # --out is a directory the user chose; files go inside it
        if esc and "--out" not in args:
            kind = "escape"
        record("hand-made", k, d, kind, err, extra={"label": label, "secs": round(secs, 2)})
    return go


def interrupt_cases(k0):
    """SIGINT in the middle of run, drop and reproduce; reproduce over a
    corrupt results.json. Each checks what the issue asks for."""
    out = []

    def run_int(k):
        d = sandbox(k)
        shutil.copy(os.path.join(REPO, "scenarios", "pendulum-swingup.toml"),
                    os.path.join(d, "scenarios"))
        p = os.path.join(d, "scenarios", "pendulum-swingup.toml")
        text = sub(open(p).read(), "simulation.duration", "20000.0")
        open(p, "w").write(text)
        rc, o, err, secs = execute(["run", p, "--out", "out"], d, timeout=60, signal_after=1.5)
        files = sorted(os.listdir(os.path.join(d, "out")))
        full = [f for f in files if f.endswith(".csv") and ".partial" not in f]
        ok = rc == 1 and "interrupted" in err and full == [] and any(".partial" in f for f in files)
        record("hand-made", k, d, "ok" if ok else f"bad interrupt ({classify(rc, err)})", err,
               extra={"label": "SIGINT during run", "files": files})
    out.append(lambda: run_int(k0))

    def drop_int(k):
        d = sandbox(k)
        p = os.path.join(d, "scenarios", "study.toml")
        open(p, "w").write(sub(seed_text("parafoil-constant.toml"), "limits.max_drops", "100000"))
        rc, o, err, secs = execute(["drop", p, "--out", "out", "--threads", "1"], d, timeout=90,
                                   signal_after=4.0)
        csv = os.path.join(d, "out", "drops.csv")
        statuses = {}
        if os.path.exists(csv):
            import csv as csvmod
            rows = list(csvmod.DictReader(l for l in open(csv) if not l.startswith("#")))
            for r in rows:
                statuses[r.get("status", "?")] = statuses.get(r.get("status", "?"), 0) + 1
        ok = rc == 1 and statuses.get("not_run", 0) > 0
        record("hand-made", k, d, "ok" if ok else f"bad interrupt ({classify(rc, err)})", err,
               extra={"label": "SIGINT during drop", "statuses": statuses})
    out.append(lambda: drop_int(k0 + 1))

    def repro_corrupt(k):
        d = sandbox(k)
        os.makedirs(os.path.join(d, "out", "rep"))
        open(os.path.join(d, "out", "rep", "results.json"), "w").write('{"experiments": {"x": {"ti')
        rc, o, err, secs = execute(["reproduce", "--only", "table-3.1", "--out", "out/rep"], d,
                                   timeout=120)
        res = os.path.join(d, "out", "rep", "results.json")
        try:
            root = json.load(open(res))
            ok = rc == 0 and root["run"]["complete"] and "warning" in err and os.path.exists(
                res + ".corrupt")
        except Exception:
            ok = False
        record("hand-made", k, d, "ok" if ok else f"bad report ({classify(rc, err)})", err,
               extra={"label": "reproduce over a truncated results.json"})
    out.append(lambda: repro_corrupt(k0 + 2))

    def repro_int(k):
        d = sandbox(k)
        rc, o, err, secs = execute(["reproduce", "--out", "out/rep"], d, timeout=120,
                                   signal_after=6.0)
        res = os.path.join(d, "out", "rep", "results.json")
        try:
            root = json.load(open(res))
            ok = rc == 1 and not root["run"]["complete"] and len(root["run"]["not_run"]) > 0
            n_done = len(root["experiments"])
        except Exception:
            ok, n_done = False, 0
        record("hand-made", k, d, "ok" if ok else f"bad interrupt ({classify(rc, err)})", err,
               extra={"label": "SIGINT during reproduce", "finished_kept": n_done})
    out.append(lambda: repro_int(k0 + 3))

    def bad_out(k):
        d = sandbox(k)
        open(os.path.join(d, "out", "file"), "w").write("x")
        rc, o, err, secs = execute(["reproduce", "--only", "table-3.1", "--out", "out/file/rep"], d,
                                   timeout=30)
        ok = rc == 1 and "out/file" in err and secs < 5
        record("hand-made", k, d, "ok" if ok else f"bad ({classify(rc, err)})", err,
               extra={"label": "reproduce --out under a file (refused before running)",
                      "secs": round(secs, 2)})
    out.append(lambda: bad_out(k0 + 4))
    return out


def main():
    global QP_SEQ
    t0 = time.time()
    # A recorded QP sequence to mutate: the constrained pendulum, cut to 8 QPs.
    d = os.path.join(A.work, "seed-qp")
    os.makedirs(d)
    rc, o, err, _ = execute(["run", os.path.join(REPO, "scenarios", "pendulum-constrained.toml"),
                             "--out", d, "--record-qp", os.path.join(d, "seq.json")], d, timeout=120)
    if rc != 0:
        sys.exit(f"recording the seed QP sequence failed: {err}")
    QP_SEQ = json.load(open(os.path.join(d, "seq.json")))
    QP_SEQ["qps"] = QP_SEQ["qps"][:8]

    jobs = []
    k = 0
    for n, make in [(A.scenario, scenario_case), (A.study, study_case), (A.wind, wind_case),
                    (A.qp, qp_case)]:
        for _ in range(n):
            jobs.append(make(k))
            k += 1
    files, flags = hand_cases()
    for cmd, name, text, label in files:
        jobs.append(hand_file_case(k, cmd, name, text, label))
        k += 1
    for args, label in flags:
        jobs.append(hand_flag_case(k, args, label))
        k += 1
    jobs += interrupt_cases(k)
    k += 5
    rng.shuffle(jobs)  # mix the slow and fast categories between the workers
    done = [0]

    def wrap(job):
        job()
        with LOCK:
            done[0] += 1
            if done[0] % 100 == 0:
                print(f"  {done[0]}/{len(jobs)} cases, {time.time() - t0:.0f} s", file=sys.stderr)

    with ThreadPoolExecutor(A.jobs) as ex:
        list(ex.map(wrap, jobs))

    cats = {}
    for r in RESULTS:
        c = cats.setdefault(r["cat"], {})
        c[r["kind"]] = c.get(r["kind"], 0) + 1
        if r.get("names_file") is False:
            c["error without file name"] = c.get("error without file name", 0) + 1
        if r.get("line0"):
            c["error at line 0"] = c.get("error at line 0", 0) + 1
    print(f"probe: seed {A.seed}, {len(RESULTS)} cases in {time.time() - t0:.0f} s, "
          f"cap {A.vmem_gb} GB, timeout {A.timeout} s, {A.jobs} jobs")
    for c in ["scenario TOML", "study TOML", "wind CSV", "QP JSON", "hand-made"]:
        counts = cats.get(c, {})
        total = sum(v for kk, v in counts.items() if not kk.startswith("error "))
        print(f"  {c:14} {total:5} cases: " + ", ".join(f"{kk} {v}" for kk, v in sorted(counts.items())))
    bad = [r for r in RESULTS if r["kind"] not in ("ok", "error")]
    if bad:
        print("cases that are not ok or a typed error:")
        for r in sorted(bad, key=lambda r: (r["cat"], r["case"])):
            print(f"  [{r['cat']}] case{r['case']:05d} {r['kind']}: {r.get('label', '')} "
                  f"{r.get('secs', '')} s :: {r['msg'][:160]}")
    unnamed = [r for r in RESULTS if r.get("names_file") is False][:10]
    if unnamed:
        print("typed errors that do not name the file (first 10):")
        for r in unnamed:
            print(f"  [{r['cat']}] case{r['case']:05d}: {r['msg'][:160]}")
    hand = [r for r in RESULTS if r["cat"] == "hand-made"]
    print("hand-made cases:")
    for r in sorted(hand, key=lambda r: r.get("label", "")):
        print(f"  {r.get('label', ''):55} {r['kind']:8} {r['msg'][:110]}")
    json.dump({"results": RESULTS, "categories": cats}, open(os.path.join(A.work, "summary.json"), "w"),
              indent=1)


main()
