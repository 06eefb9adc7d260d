#!/usr/bin/env python3
"""One MuZero learner step of a sylva training config, in JAX on the CPU: the anchor for
`sylva bench learner` (agent/src/learner.rs `Learner::step_on`, networks in agent/src/net.rs).

The same network and step as the Rust learner, read from the config's every key
(`sylva config train C`) and the network input the Rust side reports (`sylva bench learner
--json`'s `input`):
  h  convs (out channels, kernel = stride, valid, bias) + ReLU on NCHW, flatten, dense to the
     latent, min-max scaled to [0, 1] per row (range clamped at 1e-5);
  g  dense [s, one_hot(a)] -> units, ReLU, then dense -> latent (min-max scaled) and a reward
     head over 2·reward_support + 1 bins;
  f  dense latent -> units, ReLU, then policy (actions) and value (2·value_support + 1) heads;
  loss  K-step unroll: policy / value / reward cross-entropies against soft targets, masked,
     steps k >= 1 scaled by 1/K, the latent's gradient halved after each dynamics step
     (s = 0.5·s + 0.5·stop_gradient(s)), total = mean(w · (value_loss_weight·value + policy +
     reward)) with importance weights w;
  Adam  burn's: beta 0.9 / 0.999, epsilon 1e-5 (burn's default), L2 weight decay added to
     the gradient (coupled, not AdamW), lr · lr_decay^(step / lr_decay_steps).
Weights are drawn as sylva draws them (uniform ±1/sqrt(fan_in), weights and biases); the
batch is random (a step's cost depends on the shapes, not the values). One jitted function does
forward, backward and Adam; the timed steps include handing it the host batch and reading back
the losses and k = 0 value logits (as `step_on` does), and exclude compilation and warm-up.

    target/jax-venv/bin/python bench/learner_jax.py --config quality-3d [--steps 30]
        [--warmup 3] [--patches] [--parts] [--sylva target/release/sylva]

(bash bench/learner_jax.sh makes the venv and runs this beside `sylva bench learner`.) Prints
one JSON object: parameter counts (this network; sylva's `NetConfig::parameters` formula; and
the tensors of a shipped policy's burn weights file, policies/*/model.bpk, whose network and
input are the config's), forward FLOPs counted and XLA's estimate for the whole step, ms per
step; with --patches the same step with each conv written as one matrix product over its
non-overlapping patches (same multiply-adds, another layout); with --parts the pieces timed
apart (forward, forward + backward, Adam, the convs and the dense part, each conv layer's
forward and weight gradient). Threads are the caller's: XLA_FLAGS and taskset.
"""

import argparse
import json
import os
import pathlib
import statistics
import struct
import subprocess
import time
import tomllib

import numpy as np

import jax
import jax.numpy as jnp
from jax import lax

ROOT = pathlib.Path(__file__).resolve().parent.parent
# env/src/rl/mod.rs `N_ACTIONS`: every task's action space is Discrete(9).
ACTIONS = 9


def sylva_out(sylva, *args):
    return subprocess.run([sylva, *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout


def read_config(sylva, name):
    """The train config with every key (sylva's own defaults), and the network input
    [planes, H, W] that sylva's learner builds for it."""
    cfg = tomllib.loads(sylva_out(sylva, "config", "train", name))
    bench = json.loads(sylva_out(sylva, "--threads", "1", "bench", "learner", "--config", name,
                                  "--steps", "1", "--warmup", "0", "--json"))
    planes, height, width = bench["input"]
    frames = cfg["net"]["frames"]
    assert planes % frames == 0, (planes, frames)
    io = {"channels": planes // frames - 1, "height": height, "width": width, "actions": ACTIONS}
    assert bench["batch"] == cfg["learner"]["batch"] and bench["unroll"] == cfg["learner"]["unroll"]
    return cfg, io


# ---------------------------------------------------------------- the network (burn's layout)

def layer_shapes(net, io):
    """(name, shape) of every parameter in MuZeroNet's order: conv weight [out, in, k, k] and
    bias [out]; Linear weight [in, out] (burn's row layout) and bias [out]."""
    shapes = []
    cin, h, w = net["frames"] * (io["channels"] + 1), io["height"], io["width"]
    for i, (ch, k) in enumerate(net["conv"]):
        shapes += [(f"convs.{i}.weight", (ch, cin, k, k)), (f"convs.{i}.bias", (ch,))]
        cin, h, w = ch, (h - k) // k + 1, (w - k) // k + 1
    lat, units, a = net["latent"], net["units"], io["actions"]
    vb, rb = 2 * net["value_support"] + 1, 2 * net["reward_support"] + 1
    for name, i, o in [("repr_out", cin * h * w, lat), ("dyn1", lat + a, units), ("dyn2", units, lat),
                       ("reward", units, rb), ("pred1", lat, units), ("policy", units, a),
                       ("value", units, vb)]:
        shapes += [(f"{name}.weight", (i, o)), (f"{name}.bias", (o,))]
    return shapes


def init_params(net, io, seed):
    rng = np.random.default_rng(seed)
    params = {}
    for name, shape in layer_shapes(net, io):
        layer = name.rsplit(".", 1)[0]
        wshape = dict(layer_shapes(net, io))[layer + ".weight"]
        fan_in = int(np.prod(wshape[1:])) if layer.startswith("convs") else wshape[0]
        k = 1.0 / np.sqrt(fan_in)
        params[name] = jnp.asarray(rng.uniform(-k, k, size=shape).astype(np.float32))
    return params


def formula_parameters(net, io):
    """sylva's `NetConfig::parameters` (agent/src/net.rs), term by term."""
    lin = lambda i, o: i * o + o
    total = 0
    cin, h, w = net["frames"] * (io["channels"] + 1), io["height"], io["width"]
    for ch, k in net["conv"]:
        total += ch * cin * k * k + ch
        cin, h, w = ch, h // k, w // k
    lat, u, a = net["latent"], net["units"], io["actions"]
    v, r = 2 * net["value_support"] + 1, 2 * net["reward_support"] + 1
    return total + sum([lin(cin * h * w, lat), lin(lat + a, u), lin(u, lat), lin(u, r), lin(lat, u),
                        lin(u, a), lin(u, v)])


def linear(p, name, x):
    return x @ p[name + ".weight"] + p[name + ".bias"]


def scale_latent(s):
    lo = jnp.min(s, axis=1, keepdims=True)
    hi = jnp.max(s, axis=1, keepdims=True)
    return (s - lo) / jnp.maximum(hi - lo, 1e-5)


def conv_patches(x, w, k):
    """The same convolution (kernel = stride, valid) as one matrix product over the
    non-overlapping k × k patches: the same multiply-adds as lax.conv, another memory layout."""
    n, c, h, wd = x.shape
    ho, wo = (h - k) // k + 1, (wd - k) // k + 1
    x = x[:, :, :ho * k, :wo * k].reshape(n, c, ho, k, wo, k).transpose(0, 2, 4, 1, 3, 5)
    y = x.reshape(n * ho * wo, c * k * k) @ w.reshape(w.shape[0], -1).T
    return y.reshape(n, ho, wo, -1).transpose(0, 3, 1, 2)


def convs(p, net, x, mode="lax"):
    for i, (_, k) in enumerate(net["conv"]):
        w = p[f"convs.{i}.weight"]
        if mode == "patches":
            x = conv_patches(x, w, k)
        else:
            x = lax.conv_general_dilated(x, w, (k, k), "VALID", dimension_numbers=("NCHW", "OIHW", "NCHW"))
        x = jax.nn.relu(x + p[f"convs.{i}.bias"][None, :, None, None])
    return x


def represent_tail(p, x):
    return scale_latent(linear(p, "repr_out", x.reshape(x.shape[0], -1)))


def dynamics(p, s, a):
    x = jax.nn.relu(linear(p, "dyn1", jnp.concatenate([s, a], axis=1)))
    return scale_latent(linear(p, "dyn2", x)), linear(p, "reward", x)


def predict(p, s):
    y = jax.nn.relu(linear(p, "pred1", s))
    return linear(p, "policy", y), linear(p, "value", y)


def ce(logits, target):
    return -jnp.sum(jax.nn.log_softmax(logits, axis=1) * target, axis=1, keepdims=True)


def unroll_loss(p, cfg, conv_out, b):
    """`step_on`'s loss from h's conv output on: the dense part of the network."""
    K, vw = cfg["learner"]["unroll"], cfg["learner"]["value_loss_weight"]
    s = represent_tail(p, conv_out)
    pol, val = predict(p, s)
    v0 = val
    value_loss = ce(val, b["values"][0]) * b["value_mask"][0][:, None]
    policy_loss = ce(pol, b["policies"][0]) * b["policy_mask"][0][:, None]
    reward_loss = jnp.zeros((s.shape[0], 1), jnp.float32)
    scale = 1.0 / K
    for k in range(1, K + 1):
        s2, r = dynamics(p, s, b["actions"][k - 1])
        s = s2 * 0.5 + lax.stop_gradient(s2) * 0.5
        pol, val = predict(p, s)
        value_loss = value_loss + ce(val, b["values"][k]) * b["value_mask"][k][:, None] * scale
        policy_loss = policy_loss + ce(pol, b["policies"][k]) * b["policy_mask"][k][:, None] * scale
        reward_loss = reward_loss + ce(r, b["rewards"][k - 1]) * scale
    total = jnp.mean((value_loss * vw + policy_loss + reward_loss) * b["weights"][:, None])
    aux = (jnp.mean(value_loss), jnp.mean(policy_loss), jnp.mean(reward_loss), lax.stop_gradient(v0))
    return total, aux


def loss_fn(p, cfg, b, mode="lax"):
    return unroll_loss(p, cfg, convs(p, cfg["net"], b["obs"], mode), b)


def adam(cfg, p, state, grads, lr):
    """burn-optim 0.22 `Adam` with `WeightDecay` (agent/src/learner.rs `Learner::new`)."""
    b1, b2, eps, wd = 0.9, 0.999, 1e-5, cfg["learner"]["weight_decay"]
    m, v, t = state
    t = t + 1
    tf = t.astype(jnp.float32)
    bc2 = jnp.sqrt(1.0 - b2 ** tf)
    factor = bc2 / (1.0 - b1 ** tf)
    new_p, new_m, new_v = {}, {}, {}
    for n in p:
        g = grads[n] + p[n] * wd if wd > 0 else grads[n]
        new_m[n] = m[n] * b1 + g * (1.0 - b1)
        new_v[n] = v[n] * b2 + jnp.square(g) * (1.0 - b2)
        new_p[n] = p[n] - (new_m[n] * factor / (jnp.sqrt(new_v[n]) + eps * bc2)) * lr
    return new_p, (new_m, new_v, t)


def make_step(cfg, mode="lax"):
    def step(p, state, b, lr):
        (total, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(p, cfg, b, mode)
        p, state = adam(cfg, p, state, grads, lr)
        return p, state, total, aux
    return jax.jit(step, donate_argnums=(0, 1))


def random_batch(rng, cfg, io):
    n, K = cfg["learner"]["batch"], cfg["learner"]["unroll"]
    planes = cfg["net"]["frames"] * (io["channels"] + 1)
    vb, rb, a = 2 * cfg["net"]["value_support"] + 1, 2 * cfg["net"]["reward_support"] + 1, io["actions"]

    def dist(*shape):
        x = rng.random(shape, dtype=np.float32)
        return x / x.sum(-1, keepdims=True)

    onehot = np.zeros((K, n, a), np.float32)
    onehot[np.arange(K)[:, None], np.arange(n)[None, :], rng.integers(0, a, (K, n))] = 1.0
    return {
        "obs": rng.random((n, planes, io["height"], io["width"]), dtype=np.float32),
        "actions": onehot,
        "values": dist(K + 1, n, vb),
        "rewards": dist(K, n, rb),
        "policies": dist(K + 1, n, a),
        "value_mask": np.ones((K + 1, n), np.float32),
        "policy_mask": np.ones((K + 1, n), np.float32),
        "weights": rng.random(n, dtype=np.float32),
    }


def decode_logits(logits, size):
    """sylva's `Support::decode_logits` (for the priorities, on the host as in `step_on`)."""
    e = np.exp(logits.astype(np.float64) - logits.max(1, keepdims=True))
    y = (e * (np.arange(logits.shape[1]) - size)).sum(1) / e.sum(1)
    eps = 0.001
    a = (np.sqrt(1 + 4 * eps * (np.abs(y) + 1 + eps)) - 1) / (2 * eps)
    return np.sign(y) * (a * a - 1)


# ---------------------------------------------------------------- burn weights file (.bpk)

def cbor(buf, i=0):
    """A minimal CBOR decoder (what a burnpack header uses): returns (value, next index)."""
    ib = buf[i]
    major, info = ib >> 5, ib & 31
    i += 1
    if info < 24:
        arg = info
    elif info in (24, 25, 26, 27):
        n = 1 << (info - 24)
        if major == 7:
            fmt = {2: ">e", 4: ">f", 8: ">d"}[n]
            return struct.unpack(fmt, buf[i:i + n])[0], i + n
        arg = int.from_bytes(buf[i:i + n], "big")
        i += n
    else:
        raise ValueError(f"CBOR item {ib:#x} not handled")
    if major == 0:
        return arg, i
    if major == 1:
        return -1 - arg, i
    if major in (2, 3):
        raw = bytes(buf[i:i + arg])
        return (raw.decode() if major == 3 else raw), i + arg
    if major == 4:
        out = []
        for _ in range(arg):
            v, i = cbor(buf, i)
            out.append(v)
        return out, i
    if major == 5:
        out = {}
        for _ in range(arg):
            k, i = cbor(buf, i)
            out[k], i = cbor(buf, i)
        return out, i
    if major == 7:
        return {20: False, 21: True, 22: None}.get(arg), i
    raise ValueError(f"CBOR major type {major} not handled")


def burnpack_shapes(path):
    """{tensor name: shape} of a burn `.bpk` file: magic "NRUB", u16 version, u32 LE metadata
    length, then CBOR metadata."""
    data = pathlib.Path(path).read_bytes()
    assert data[:4] == b"NRUB", path
    (length,) = struct.unpack("<I", data[6:10])
    meta, _ = cbor(data[10:10 + length])
    return {name: tuple(t["shape"]) for name, t in meta["tensors"].items()}


def rust_weights_count(cfg, io, label):
    """Parameters of the shipped policy's weights file (written by burn from a `MuZeroNet`),
    when that policy's network and input are the config's."""
    policies = ROOT / "policies"
    stem = pathlib.Path(label).stem
    dirs = sorted(policies.iterdir()) if policies.is_dir() else []
    # The policy of the config's own name first, then any with the same network and input.
    for d in sorted(dirs, key=lambda d: d.name != stem):
        spec_path = d / "policy.json"
        if not spec_path.exists() or not (d / "model.bpk").exists():
            continue
        spec = json.loads(spec_path.read_text())
        if spec.get("net") == cfg["net"] and spec.get("io") == io:
            return str(d.relative_to(ROOT)), burnpack_shapes(d / "model.bpk")
    return None, None


# ---------------------------------------------------------------- timing

def time_fn(fn, args_list, steps, warmup):
    """Median and mean ms of fn over `steps` calls after `warmup` (first call compiles)."""
    for i in range(warmup):
        jax.block_until_ready(fn(*args_list(i)))
    times = []
    for i in range(steps):
        args = args_list(i)
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t)
    return {"median_ms": statistics.median(times) * 1e3, "mean_ms": statistics.fmean(times) * 1e3}


def counted_flops(cfg, io):
    """Multiply-adds × 2 of the forward pass (convs, dense layers), per step of the batch."""
    net, n, K = cfg["net"], cfg["learner"]["batch"], cfg["learner"]["unroll"]
    cin, h, w = net["frames"] * (io["channels"] + 1), io["height"], io["width"]
    conv = 0
    for ch, k in net["conv"]:
        h, w = (h - k) // k + 1, (w - k) // k + 1
        conv += 2 * n * ch * h * w * cin * k * k
        cin = ch
    lat, u, a = net["latent"], net["units"], io["actions"]
    vb, rb = 2 * net["value_support"] + 1, 2 * net["reward_support"] + 1
    pred = 2 * n * (lat * u + u * a + u * vb)
    dyn = 2 * n * ((lat + a) * u + u * lat + u * rb)
    dense = 2 * n * cin * h * w * lat + (K + 1) * pred + K * dyn
    return {"conv_forward": conv, "dense_forward": dense}


def timed_steps(cfg, io, mode, batches, steps, warmup):
    """Compile the step (`mode`'s convolutions), then `warmup` untimed and `steps` timed steps
    from fresh weights; returns the timings, compile seconds, XLA's FLOP estimate, losses."""
    net, lc = cfg["net"], cfg["learner"]
    params = init_params(net, io, cfg["seed"])
    zeros = lambda: {k: jnp.zeros_like(v) for k, v in params.items()}
    state = [params, (zeros(), zeros(), jnp.zeros((), jnp.int32))]
    n_step = [0]
    t0 = time.perf_counter()
    compiled = make_step(cfg, mode).lower(state[0], state[1], batches[0], np.float32(lc["lr"])).compile()
    compile_s = time.perf_counter() - t0
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost

    def one_step(b):
        lr = lc["lr"] * lc["lr_decay"] ** (n_step[0] / lc["lr_decay_steps"])
        p, st, total, (vl, pl, rl, v0) = compiled(state[0], state[1], b, np.float32(lr))
        state[0], state[1] = p, st
        n_step[0] += 1
        # Read back what step_on reads: the losses and the decoded k = 0 values.
        losses = (float(total), float(vl), float(pl), float(rl))
        decode_logits(np.asarray(v0), net["value_support"])
        return losses

    first = None
    for i in range(warmup):
        losses = one_step(batches[i % len(batches)])
        first = first or losses
    times = []
    for i in range(steps):
        b = batches[(warmup + i) % len(batches)]
        t = time.perf_counter()
        last = one_step(b)
        times.append(time.perf_counter() - t)
    return {
        "median_ms": statistics.median(times) * 1e3,
        "mean_ms": statistics.fmean(times) * 1e3,
        "min_ms": min(times) * 1e3,
        "compile_s": round(compile_s, 3),
        "xla_flops_estimate": cost.get("flops") if cost else None,
        "loss_first": first, "loss_last": last,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="quality-3d", help="training config: preset or .toml")
    ap.add_argument("--sylva", default=str(ROOT / "target/release/sylva"))
    ap.add_argument("--steps", type=int, default=30, help="timed steps")
    ap.add_argument("--warmup", type=int, default=3, help="untimed steps after compiling")
    ap.add_argument("--patches", action="store_true",
                    help="also time the step with each conv written as one matrix product over its patches")
    ap.add_argument("--parts", action="store_true", help="also time the step's pieces apart")
    ap.add_argument("--threads", type=int, default=None, help="label only (the caller sets XLA_FLAGS / taskset)")
    args = ap.parse_args()

    cfg, io = read_config(args.sylva, args.config)
    net, lc = cfg["net"], cfg["learner"]
    shapes = dict(layer_shapes(net, io))
    counts = {"jax": sum(int(v.size) for v in init_params(net, io, 0).values()),
              "sylva_formula": formula_parameters(net, io)}
    policy_dir, bpk = rust_weights_count(cfg, io, args.config)
    if bpk is not None:
        counts["sylva_weights_file"] = sum(int(np.prod(s)) for s in bpk.values())
        counts["weights_file"] = policy_dir + "/model.bpk"
        counts["same_shapes_as_weights_file"] = bpk == shapes
    assert counts["jax"] == counts["sylva_formula"], counts

    rng = np.random.default_rng(0)
    batches = [random_batch(rng, cfg, io) for _ in range(4)]
    out = {
        "config": args.config,
        "backend": f"jax {jax.__version__} {jax.devices()[0].platform}",
        "threads": args.threads,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "batch": lc["batch"], "unroll": lc["unroll"],
        "input": [net["frames"] * (io["channels"] + 1), io["height"], io["width"]],
        "actions": io["actions"],
        "parameters": counts,
        "flops_forward": counted_flops(cfg, io),
        "learner_steps": args.steps,
    }
    out.update(timed_steps(cfg, io, "lax", batches, args.steps, args.warmup))
    if args.patches:
        p = init_params(net, io, cfg["seed"])
        x = jnp.asarray(batches[0]["obs"])
        a, b = convs(p, net, x, "lax"), convs(p, net, x, "patches")
        out["patches"] = timed_steps(cfg, io, "patches", batches, args.steps, args.warmup)
        out["patches"]["max_abs_diff_conv_output"] = float(jnp.max(jnp.abs(a - b)))
    if args.parts:
        out["parts_ms"] = parts(cfg, io, init_params(net, io, cfg["seed"]), batches, args.steps, args.warmup)
    print(json.dumps(out))


def parts(cfg, io, params, batches, steps, warmup):
    """Median ms of the step's pieces, each jitted on its own (they do not add up exactly: the
    whole step is one XLA program, fused across the pieces)."""
    net = cfg["net"]
    dev = [jax.device_put(b) for b in batches]
    p = jax.device_put(params)
    arg = lambda i: dev[i % len(dev)]
    conv_p = {k: v for k, v in p.items() if k.startswith("convs")}
    dense_p = {k: v for k, v in p.items() if not k.startswith("convs")}
    conv_fwd = jax.jit(lambda cp, x: convs(cp, net, x))
    conv_outs = [conv_fwd(conv_p, b["obs"]) for b in dev]
    cot = [jax.random.normal(jax.random.key(i), c.shape) for i, c in enumerate(conv_outs)]

    def conv_vjp(cp, x, g, mode):
        y, back = jax.vjp(lambda q: convs(q, net, x, mode), cp)
        return y, back(g)

    def dense_loss(dp, c, b):
        return unroll_loss(dp, cfg, c, b)[0]

    fwd = jax.jit(lambda q, b: loss_fn(q, cfg, b)[0])
    fwdbwd = jax.jit(lambda q, b: jax.value_and_grad(lambda r: loss_fn(r, cfg, b)[0])(q))
    grads = fwdbwd(p, dev[0])[1]
    zeros = {k: jnp.zeros_like(v) for k, v in p.items()}
    opt = jax.jit(lambda q, m, v, g: adam(cfg, q, (m, v, jnp.int32(3)), g, jnp.float32(1e-3)))
    res = {
        "forward": time_fn(fwd, lambda i: (p, arg(i)), steps, warmup),
        "forward_backward": time_fn(fwdbwd, lambda i: (p, arg(i)), steps, warmup),
        "adam": time_fn(opt, lambda i: (p, zeros, zeros, grads), steps, warmup),
        "dense_forward": time_fn(jax.jit(dense_loss), lambda i: (dense_p, conv_outs[i % 4], arg(i)), steps, warmup),
        "dense_forward_backward": time_fn(jax.jit(jax.value_and_grad(dense_loss)),
                                          lambda i: (dense_p, conv_outs[i % 4], arg(i)), steps, warmup),
    }
    for mode in ("lax", "patches"):
        res[f"convs_forward_{mode}"] = time_fn(jax.jit(lambda cp, x, m=mode: convs(cp, net, x, m)),
                                               lambda i: (conv_p, arg(i)["obs"]), steps, warmup)
        res[f"convs_forward_backward_{mode}"] = time_fn(
            jax.jit(lambda cp, x, g, m=mode: conv_vjp(cp, x, g, m)),
            lambda i: (conv_p, arg(i)["obs"], cot[i % len(cot)]), steps, warmup)
    # Each conv layer alone: forward, and its weight gradient (h's input needs no gradient).
    x = dev[0]["obs"]
    for i, (_, k) in enumerate(net["conv"]):
        w, bias = p[f"convs.{i}.weight"], p[f"convs.{i}.bias"]
        one = lambda w_, x_, k=k, b_=bias: jax.nn.relu(
            lax.conv_general_dilated(x_, w_, (k, k), "VALID", dimension_numbers=("NCHW", "OIHW", "NCHW"))
            + b_[None, :, None, None])
        g = jnp.ones_like(one(w, x))
        res[f"conv{i}_forward"] = time_fn(jax.jit(one), lambda j: (w, x), steps, warmup)
        res[f"conv{i}_weight_grad"] = time_fn(
            jax.jit(lambda w_, x_, g_, f=one: jax.vjp(lambda q: f(q, x_), w_)[1](g_)), lambda j: (w, x, g), steps, warmup)
        x = one(w, x)
    return {k: round(v["median_ms"], 3) for k, v in res.items()}


if __name__ == "__main__":
    main()
