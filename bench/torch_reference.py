#!/usr/bin/env python3
"""PyTorch reference of carp's own CarPlanner model (train/src/model/), for a like-for-like
speed comparison with `carp bench --what train`.

Benchmark-only: needs `torch` (plain PyPI); never used by tests or CI.

It mirrors, module by module and shape by shape, what carp's burn code computes:

- PointNet (train/src/model/pointnet.rs): Linear -> LayerNorm -> ReLU -> Linear per point, then
  a masked max over the element's valid points (padded points get -1e9), zero for empty elements.
- Backbone (encoder.rs): PointNets for ego / agents / static objects (the agent PointNet for all
  three), lanes (3 D_M per point) and polygons, concatenated and fused by a pre-norm Transformer
  encoder (burn's TransformerEncoder: no final norm, attention masked with -1e4, dropout on
  attention weights, after attention and after the feed-forward, and inside the feed-forward).
- Transition model (transition.rs): backbone + MLP decoding T x (dx, dy, dh) per agent, L1 on
  valid steps.
- Mode selector (selector.rs): N_lat x N_lon queries (route PointNet feature (x mode-dropout
  keep) concatenated with j/N_lon repeated over D, Linear 2D -> D), pre-norm Transformer decoder
  (self-attention, cross-attention, feed-forward), score MLP, side-task MLP; CE + side L1.
- Generator (generator.rs, ivm.rs, rollout.rs): per step the invariant-view module (K nearest
  agents at their predicted poses, K nearest lanes / polygons, K_r route points from the nearest
  one, all in the ego frame), PointNets, the backbone's self-attention fusion, a mode query
  cross-attending through the decoder, policy (3 means, 3 log-stds) and value MLPs.
- IL step (il.rs): frozen transition predictions (no grad, eval), selector loss, L1 of the
  autoregressive mean rollout (T' = 8 steps, gradients through every step) vs the expert.
- RL step (rl.rs): selector loss + PPO: a no-grad rollout of pi_old with sampled actions,
  rewards (-displacement, -1 on collision with a predicted agent box or leaving the road),
  GAE (gamma 0.1, lambda 0.9), normalised advantages, then pi's clipped surrogate, value and
  entropy losses evaluated on all B x T' views in one batch (weights 100 / 3 / 0.001).
- AdamW (lr 1e-4, weight decay 1e-2) over every parameter of the planner (transition model
  included: it gets no gradient, so it is not updated, as in carp).

Feature shapes are SPEC section 4 (H+1 = 21, N = 48, S = 16, 64 lanes + 16 polygons of 20 points,
5 routes of 80 points, 12 longitudinal modes, K = 24 agents / 40 map elements / 20 route points),
D = 256, 3 layers, 8 heads, dropout 0.1, batch 64, on a synthetic straight-road batch built like
carp's testkit::synthetic_batch.

Usage: torch_reference.py [--threads 2] [--steps 3] [--batch 64] [--json] [--params-only]
"""

import argparse
import copy
import json
import math
import resource
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

D_A = 10
D_M = 9
ACTION_SCALE = (5.0, 1.0, 0.2)
INIT_LOG_STD = -1.609438
HALF_LN_2PI = 0.9189385
MIN_FLOAT = -1.0e4  # burn's MultiHeadAttention mask fill
REAR_AXLE_TO_CENTER = 1.461
ROAD_HALF_WIDTH = 5.25
LANE_WIDTH = 3.5


class Cfg:
    """carp's configs/train/default.yaml + FeatureConfig::default()."""

    d = 256
    layers = 3
    heads = 8
    ff_mult = 4
    dropout = 0.1
    log_std_min, log_std_max = -5.0, 0.0
    h1, t, n, s, m, p, np_, l, r, lon = 21, 8, 48, 16, 64, 16, 20, 5, 80, 12
    ka, km, kr = 24, 40, 20
    horizon = 8
    dt = 1.0
    lr = 1e-4
    weight_decay = 1e-2
    gamma, lam, clip = 0.1, 0.9, 0.2
    w_value, w_policy, w_entropy = 3.0, 100.0, 0.001
    selector_weight, side_weight, il_weight = 1.0, 1.0, 1.0
    mode_dropout_prob = 0.1

    @property
    def k_lanes(self):
        total = max(self.m + self.p, 1)
        return max(min((self.km * self.m + total // 2) // total, self.m), min(1, self.m))

    @property
    def k_polys(self):
        return max(min(self.km - self.k_lanes, self.p), min(1, self.p))


# ----------------------------------------------------------------------------- modules


class Mlp(nn.Module):
    def __init__(self, i, h, o):
        super().__init__()
        self.l1 = nn.Linear(i, h)
        self.l2 = nn.Linear(h, o)

    def forward(self, x):
        return self.l2(F.relu(self.l1(x)))


class PointNet(nn.Module):
    def __init__(self, i, d):
        super().__init__()
        self.l1 = nn.Linear(i, d)
        self.norm = nn.LayerNorm(d)
        self.l2 = nn.Linear(d, d)

    def forward(self, x, valid):
        """x [B, E, P, F], valid [B, E, P] -> [B, E, D], [B, E]."""
        h = self.l2(F.relu(self.norm(self.l1(x))))
        pen = ((valid - 1.0) * 1e9).unsqueeze(3)
        pooled = (h + pen).amax(2)
        elem = valid.amax(2)
        return pooled * elem.unsqueeze(2), elem


class Mha(nn.Module):
    """burn's MultiHeadAttention: q, k, v, o projections, scores / sqrt(d_k), pad mask -1e4,
    softmax, dropout on the weights."""

    def __init__(self, d, heads, dropout):
        super().__init__()
        self.query = nn.Linear(d, d)
        self.key = nn.Linear(d, d)
        self.value = nn.Linear(d, d)
        self.output = nn.Linear(d, d)
        self.heads = heads
        self.dk = d // heads
        self.drop = nn.Dropout(dropout)

    def forward(self, q, kv, pad=None):
        b, lq, d = q.shape
        lk = kv.shape[1]
        h, dk = self.heads, self.dk
        qh = self.query(q).view(b, lq, h, dk).transpose(1, 2)
        kh = self.key(kv).view(b, lk, h, dk).transpose(1, 2)
        vh = self.value(kv).view(b, lk, h, dk).transpose(1, 2)
        s = qh @ kh.transpose(2, 3) / math.sqrt(dk)
        if pad is not None:
            s = s.masked_fill(pad[:, None, None, :], MIN_FLOAT)
        w = self.drop(torch.softmax(s, 3))
        ctx = (w @ vh).transpose(1, 2).reshape(b, lq, d)
        return self.output(ctx)


class Pwff(nn.Module):
    def __init__(self, d, ff, dropout):
        super().__init__()
        self.linear_inner = nn.Linear(d, ff)
        self.linear_outer = nn.Linear(ff, d)
        self.drop = nn.Dropout(dropout)

    def forward(self, x):
        return self.linear_outer(self.drop(F.relu(self.linear_inner(x))))


class EncoderLayer(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.mha = Mha(c.d, c.heads, c.dropout)
        self.pwff = Pwff(c.d, c.d * c.ff_mult, c.dropout)
        self.norm_1 = nn.LayerNorm(c.d)
        self.norm_2 = nn.LayerNorm(c.d)
        self.drop = nn.Dropout(c.dropout)

    def forward(self, x, pad):
        n2 = self.norm_2(x)
        x = x + self.drop(self.mha(n2, n2, pad))
        return x + self.drop(self.pwff(self.norm_1(x)))


class DecoderLayer(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.self_attn = Mha(c.d, c.heads, c.dropout)
        self.cross_attn = Mha(c.d, c.heads, c.dropout)
        self.pwff = Pwff(c.d, c.d * c.ff_mult, c.dropout)
        self.norm_1 = nn.LayerNorm(c.d)
        self.norm_2 = nn.LayerNorm(c.d)
        self.norm_3 = nn.LayerNorm(c.d)
        self.drop = nn.Dropout(c.dropout)

    def forward(self, x, mem, mem_pad):
        n3 = self.norm_3(x)
        x = x + self.drop(self.self_attn(n3, n3))
        x = x + self.drop(self.cross_attn(self.norm_1(x), mem, mem_pad))
        return x + self.drop(self.pwff(self.norm_2(x)))


class Encoder(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.layers = nn.ModuleList([EncoderLayer(c) for _ in range(c.layers)])

    def forward(self, x, pad):
        for layer in self.layers:
            x = layer(x, pad)
        return x


class Decoder(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.layers = nn.ModuleList([DecoderLayer(c) for _ in range(c.layers)])

    def forward(self, x, mem, mem_pad):
        for layer in self.layers:
            x = layer(x, mem, mem_pad)
        return x


class Backbone(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.agent = PointNet(D_A, c.d)
        self.lane = PointNet(3 * D_M, c.d)
        self.polygon = PointNet(D_M, c.d)
        self.route = PointNet(D_M, c.d)
        self.fusion = Encoder(c)

    def encode(self, bt):
        ego_f, ego_v = self.agent(bt["ego_history"].unsqueeze(1), bt["ego_history_valid"].unsqueeze(1))
        ag_f, ag_v = self.agent(bt["agents"], bt["agents_valid"])
        st_f, st_v = self.agent(bt["static"].unsqueeze(2), bt["static_valid"].unsqueeze(2))
        ln_f, ln_v = self.lane(bt["lanes"], bt["lanes_pv"])
        pg_f, pg_v = self.polygon(bt["polygons"], bt["polygons_pv"])
        tokens = torch.cat([ego_f, ag_f, st_f, ln_f, pg_f], 1)
        pad = torch.cat([ego_v, ag_v, st_v, ln_v, pg_v], 1) < 0.5
        return self.fusion(tokens, pad), pad


def heading(cos_sin):
    return torch.atan2(cos_sin[..., 1:2], cos_sin[..., 0:1])


class Transition(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.backbone = Backbone(c)
        self.head = Mlp(c.d, c.d, c.t * 3)
        self.c = c

    def forward(self, bt):
        b, n = bt["agents"].shape[:2]
        tok, _ = self.backbone.encode(bt)
        scale = torch.tensor([10.0, 10.0, 1.0])
        delta = self.head(tok[:, 1 : 1 + n]).view(b, n, self.c.t, 3) * scale
        last = bt["agents"][:, :, -1:, 0:4]
        cur = torch.cat([last[..., 0:2], heading(last[..., 2:4])], 3)
        return delta + cur

    def loss(self, pred, bt):
        v = bt["agents_future_valid"]
        l1 = (pred - bt["agents_future"]).abs().sum(3)
        return (l1 * v).sum() / v.sum().clamp_min(1.0)


class Selector(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.backbone = Backbone(c)
        self.mode_proj = nn.Linear(2 * c.d, c.d)
        self.decoder = Decoder(c)
        self.score = Mlp(c.d, c.d, 1)
        self.side = Mlp(c.d, c.d, c.t * 3)
        self.c = c

    def forward(self, bt, route_keep):
        c = self.c
        tok, pad = self.backbone.encode(bt)
        b, _, d = tok.shape
        rf, rv = self.backbone.route(bt["routes"], bt["routes_pv"])
        rf = rf * route_keep.unsqueeze(2)
        lon = (torch.arange(c.lon, dtype=torch.float32) / c.lon).view(1, 1, c.lon, 1).expand(b, c.l, c.lon, d)
        q = self.mode_proj(torch.cat([rf.unsqueeze(2).expand(b, c.l, c.lon, d), lon], 3)).reshape(b, c.l * c.lon, d)
        mv = rv.unsqueeze(2).expand(b, c.l, c.lon).reshape(b, c.l * c.lon)
        out = self.decoder(q, tok, pad)
        logits = self.score(out).view(b, -1).masked_fill(mv < 0.5, -1e4)
        side = self.side(out).view(b, c.l * c.lon, c.t, 3)
        return logits, side


def frame(ego):
    x = ego.shape[0]
    col = lambda i: ego[:, i].view(x, 1, 1, 1)
    return col(0), col(1), torch.cos(col(2)), torch.sin(col(2))


def to_local(pts, offsets, f):
    ex, ey, co, si = f
    parts, at = [], 0
    c = pts.shape[3]
    for o in offsets:
        if o > at:
            parts.append(pts[..., at:o])
        px, py = pts[..., o : o + 1] - ex, pts[..., o + 1 : o + 2] - ey
        pc, ps = pts[..., o + 2 : o + 3], pts[..., o + 3 : o + 4]
        parts += [px * co + py * si, py * co - px * si, pc * co + ps * si, ps * co - pc * si]
        at = o + 4
    if at < c:
        parts.append(pts[..., at:c])
    return torch.cat(parts, 3)


class Scene:
    """IvmScene: the per-batch tensors the IVM gathers from."""

    def __init__(self, bt):
        b, n = bt["agents"].shape[:2]
        self.agents_attr = bt["agents"][:, :, -1]
        self.agents_valid = bt["agents_valid"][:, :, -1]
        self.ego_attr = bt["ego_history"][:, -1]
        self.lanes = bt["lanes"].flatten(0, 1)
        self.lanes_pv = bt["lanes_pv"].flatten(0, 1)
        self.polys = bt["polygons"].flatten(0, 1)
        self.polys_pv = bt["polygons_pv"].flatten(0, 1)
        self.routes = bt["routes"].flatten(0, 1)
        self.routes_pv = bt["routes_pv"].flatten(0, 1)
        self.b = b


def view_tokens(c, sc, view, hist_keep):
    """ivm.rs view_tokens: PointNet inputs of X views."""
    bidx, ridx = view["batch_idx"], view["route_idx"]
    ego, vel = view["ego_pose"], view["ego_vel"]
    x = bidx.shape[0]
    f = frame(ego)
    ex, ey, co, si = f
    col = lambda t, i: t[:, i].view(x, 1, 1, 1)
    # Ego.
    ea = sc.ego_attr[bidx].view(x, 1, 1, D_A)
    keep = hist_keep.view(x, 1, 1, 1)
    h = col(ego, 2)
    ego_pt = torch.cat(
        [col(ego, 0), col(ego, 1), torch.cos(h), torch.sin(h), col(vel, 0) * keep, col(vel, 1) * keep,
         ea[..., 6:8], torch.zeros_like(ea[..., 8:9]), ea[..., 9:10]], 3)
    ego_tok = (to_local(ego_pt, [0], f), torch.ones(x, 1, 1))
    # Agents at their step poses.
    n = c.n
    attr = sc.agents_attr[bidx].view(x, n, 1, D_A)
    valid = sc.agents_valid[bidx]
    ap = view["agent_pose"].view(x, n, 1, 3)
    av = view["agent_vel"].view(x, n, 1, 2)
    ah = ap[..., 2:3]
    pts = torch.cat([ap[..., 0:2], torch.cos(ah), torch.sin(ah), av, attr[..., 6:8],
                     torch.zeros_like(attr[..., 8:9]), attr[..., 9:10]], 3)
    pts = to_local(pts, [0], f)
    vxa, vya = pts[..., 4:5], pts[..., 5:6]
    pts = torch.cat([pts[..., 0:4], vxa * co + vya * si, vya * co - vxa * si, pts[..., 6:]], 3)
    d = ((ap[..., 0:1] - ex) ** 2).view(x, n) + ((ap[..., 1:2] - ey) ** 2).view(x, n) + (1.0 - valid) * 1e9
    idx = torch.topk(-d, c.ka, 1).indices
    agents = (torch.gather(pts.view(x, n, D_A), 1, idx.unsqueeze(2).expand(x, c.ka, D_A)).view(x, c.ka, 1, D_A),
              torch.gather(valid, 1, idx).view(x, c.ka, 1))

    # Map elements.
    def pick(src, pv, e, k):
        be, p, fch = src.shape
        xy = src[:, :, 0:2].view(sc.b, e, p, 2)[bidx]
        v = pv.view(sc.b, e, p)[bidx]
        dd = (xy[..., 0] - ex.view(x, 1, 1)) ** 2 + (xy[..., 1] - ey.view(x, 1, 1)) ** 2 + (1.0 - v) * 1e9
        idx = torch.topk(-dd.amin(2), k, 1).indices
        flat = (idx + bidx.view(x, 1) * e).view(-1)
        return src[flat].view(x, k, p, fch), pv[flat].view(x, k, p)

    lp, lv = pick(sc.lanes, sc.lanes_pv, c.m, c.k_lanes)
    pp, pv = pick(sc.polys, sc.polys_pv, c.p, c.k_polys)
    lanes = (to_local(lp, [0, D_M, 2 * D_M], f), lv)
    polys = (to_local(pp, [0], f), pv)
    # Route: K_r points from the one nearest the ego.
    rsel = bidx * c.l + ridx
    rp, rv = sc.routes[rsel], sc.routes_pv[rsel]
    d = (rp[:, :, 0] - ex.view(x, 1)) ** 2 + (rp[:, :, 1] - ey.view(x, 1)) ** 2 + (1.0 - rv) * 1e9
    start = d.argmin(1, keepdim=True)
    raw = start + torch.arange(c.kr).view(1, c.kr)
    inside = (raw <= c.r - 1).float()
    idx = raw.clamp_max(c.r - 1)
    g = torch.gather(rp, 1, idx.unsqueeze(2).expand(x, c.kr, D_M))
    rvv = torch.gather(rv, 1, idx) * inside
    route = (to_local(g.view(x, 1, c.kr, D_M), [0], f), rvv.view(x, 1, c.kr))
    return ego_tok, agents, lanes, polys, route


class Generator(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.backbone = Backbone(c)
        self.mode_proj = nn.Linear(2 * c.d, c.d)
        self.vanilla_query = nn.Linear(1, c.d)  # unused with consistent autoregression (as in carp)
        self.decoder = Decoder(c)
        self.policy = Mlp(c.d, c.d, 6)
        self.value = Mlp(c.d, c.d, 1)
        self.c = c

    def step(self, sc, view, lon, route_keep, hist_keep):
        c = self.c
        bb = self.backbone
        ego, agents, lanes, polys, route = view_tokens(c, sc, view, hist_keep)
        x = lon.shape[0]
        ego_f, ego_v = bb.agent(*ego)
        ag_f, ag_v = bb.agent(*agents)
        ln_f, ln_v = bb.lane(*lanes)
        pg_f, pg_v = bb.polygon(*polys)
        mem = torch.cat([ego_f, ag_f, ln_f, pg_f], 1)
        pad = torch.cat([ego_v, ag_v, ln_v, pg_v], 1) < 0.5
        mem = bb.fusion(mem, pad)
        rf, _ = bb.route(*route)
        rf = rf * route_keep.view(x, 1, 1)
        q = self.mode_proj(torch.cat([rf, lon.view(x, 1, 1).expand(x, 1, c.d)], 2))
        out = self.decoder(q, mem, pad).view(x, c.d)
        p = self.policy(out)
        scale = torch.tensor(ACTION_SCALE).view(1, 3)
        mean = p[:, 0:3] * scale
        log_std = (p[:, 3:6] + INIT_LOG_STD).clamp(c.log_std_min, c.log_std_max) + scale.log()
        return mean, log_std, self.value(out).view(x)


class Planner(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.transition = Transition(c)
        self.selector = Selector(c)
        self.generator = Generator(c)


def apply_action(ego, a):
    h = ego[:, 2:3]
    co, si = torch.cos(h), torch.sin(h)
    nx = ego[:, 0:1] + a[:, 0:1] * co - a[:, 1:2] * si
    ny = ego[:, 1:2] + a[:, 0:1] * si + a[:, 1:2] * co
    return torch.cat([nx, ny, h + a[:, 2:3]], 1)


def rollout(c, gen, bt, pred, spec, noise=None):
    """rollout.rs: T' autoregressive steps over X views (one per sample here)."""
    sc = Scene(bt)
    bidx = spec["batch_idx"]
    last = bt["ego_history"][:, -1, 0:6]
    ego = torch.cat([last[:, 0:2], heading(last[:, 2:4])], 1)[bidx]
    vel = last[:, 4:6][bidx]
    alast = bt["agents"][:, :, -1, 0:6]
    a_pose = torch.cat([alast[..., 0:2], heading(alast[..., 2:4])], 2)
    a_vel = alast[..., 4:6]
    views, outs, actions, poses = [], [], [], []
    for t in range(c.horizon):
        if t > 0:
            p = pred[:, :, t - 1]
            a_vel = (p[..., 0:2] - a_pose[..., 0:2]) / c.dt
            a_pose = p
        view = dict(batch_idx=bidx, route_idx=spec["route_idx"], ego_pose=ego, ego_vel=vel,
                    agent_pose=a_pose[bidx], agent_vel=a_vel[bidx])
        mean, log_std, value = gen.step(sc, view, spec["lon"], spec["route_keep"], spec["hist_keep"])
        if noise is None:
            action = mean
        else:
            action = (mean + log_std.exp() * noise[:, t]).detach()
        nxt = apply_action(ego, action)
        vel = (nxt[:, 0:2] - ego[:, 0:2]) / c.dt
        ego = nxt
        views.append(view)
        outs.append((mean, log_std, value))
        actions.append(action)
        poses.append(nxt)
    return views, outs, actions, poses


def log_prob(x, mean, log_std):
    z = (x - mean) / log_std.exp()
    return (-0.5 * z * z - log_std - HALF_LN_2PI).sum(1)


# ----------------------------------------------------------------------------- losses


def selector_loss(c, planner, bt, route_keep):
    logits, side = planner.selector(bt, route_keep)
    tgt = bt["mode"]
    w = (tgt >= 0).float()
    idx = tgt.clamp_min(0)
    lp = torch.log_softmax(logits, 1).gather(1, idx.view(-1, 1)).view(-1)
    ce = -(lp * w).sum() / w.sum().clamp_min(1.0)
    b = logits.shape[0]
    traj = side[torch.arange(b), idx]
    v = bt["ego_future_valid"]
    l1 = (traj - bt["ego_future"]).abs().sum(2)
    side_l = (l1 * v).sum() / v.sum().clamp_min(1.0)
    return (ce + c.side_weight * side_l) * c.selector_weight


def positive_spec(c, bt, route_keep):
    b = bt["mode"].shape[0]
    lat = bt["mode_lat"].clamp_min(0)
    return dict(
        batch_idx=torch.arange(b),
        route_idx=lat,
        lon=bt["mode_lon"].clamp_min(0).float() / c.lon,
        route_keep=route_keep[torch.arange(b), lat],
        hist_keep=torch.ones(b),
    )


def draw_route_keep(c, b, gen):
    drop = torch.rand(b, generator=gen) < c.mode_dropout_prob
    return (~drop).float().view(b, 1).expand(b, c.l).contiguous()


def frozen_predictions(planner, bt):
    planner.transition.eval()
    with torch.no_grad():
        return planner.transition(bt)


def il_loss(c, planner, bt, gen):
    pred = frozen_predictions(planner, bt)
    rk = draw_route_keep(c, bt["mode"].shape[0], gen)
    sel = selector_loss(c, planner, bt, rk)
    spec = positive_spec(c, bt, rk)
    _, _, _, poses = rollout(c, planner.generator, bt, pred, spec)
    traj = torch.stack(poses, 1)
    gt = bt["ego_future"][:, : c.horizon]
    v = bt["ego_future_valid"][:, : c.horizon]
    l1 = (traj - gt).abs().sum(2)
    return sel + c.il_weight * (l1 * v).sum() / v.sum().clamp_min(1.0)


def box_corners(x, y, h, length, width):
    """[..., 4, 2] corners of oriented boxes."""
    co, si = torch.cos(h), torch.sin(h)
    dl = torch.tensor([1.0, 1.0, -1.0, -1.0]) * 0.5
    dw = torch.tensor([1.0, -1.0, -1.0, 1.0]) * 0.5
    lx = dl * length.unsqueeze(-1)
    wy = dw * width.unsqueeze(-1)
    cx = x.unsqueeze(-1) + lx * co.unsqueeze(-1) - wy * si.unsqueeze(-1)
    cy = y.unsqueeze(-1) + lx * si.unsqueeze(-1) + wy * co.unsqueeze(-1)
    return torch.stack([cx, cy], -1)


def overlaps(a, b):
    """Separating-axis test of convex quads a, b [..., 4, 2] -> [...] bool."""
    sep = torch.zeros(a.shape[:-2], dtype=torch.bool)
    for poly in (a, b):
        for i in range(2):
            e = poly[..., i + 1, :] - poly[..., i, :]
            axis = torch.stack([-e[..., 1], e[..., 0]], -1).unsqueeze(-2)
            pa = (a * axis).sum(-1)
            pb = (b * axis).sum(-1)
            sep |= (pa.amax(-1) < pb.amin(-1)) | (pb.amax(-1) < pa.amin(-1))
    return ~sep


def rewards(c, bt, pred, poses):
    """rewards.rs step_rewards: -displacement, -1 on collision or off the road strip."""
    ego = torch.stack(poses, 1)  # [B, T', 3]
    b = ego.shape[0]
    gt = bt["ego_future"][:, : c.horizon]
    v = bt["ego_future_valid"][:, : c.horizon]
    de = ((ego[..., 0:2] - gt[..., 0:2]) ** 2).sum(-1).sqrt() * v
    el = bt["ego_history"][:, -1, 6].view(b, 1).expand(b, c.horizon)
    ew = bt["ego_history"][:, -1, 7].view(b, 1).expand(b, c.horizon)
    cx = ego[..., 0] + REAR_AXLE_TO_CENTER * torch.cos(ego[..., 2])
    cy = ego[..., 1] + REAR_AXLE_TO_CENTER * torch.sin(ego[..., 2])
    ec = box_corners(cx, cy, ego[..., 2], el, ew)  # [B, T', 4, 2]
    ap = pred[:, :, : c.horizon].transpose(1, 2)  # [B, T', N, 3]
    al = bt["agents"][:, :, -1, 6].clamp_min(0.1).view(b, 1, -1).expand(b, c.horizon, c.n)
    aw = bt["agents"][:, :, -1, 7].clamp_min(0.1).view(b, 1, -1).expand(b, c.horizon, c.n)
    ac = box_corners(ap[..., 0], ap[..., 1], ap[..., 2], al, aw)  # [B, T', N, 4, 2]
    av = (bt["agents_valid"][:, :, -1] > 0.5).view(b, 1, -1)
    coll = (overlaps(ec.unsqueeze(2).expand_as(ac), ac) & av).any(-1)
    off = (ec[..., 1].abs() > ROAD_HALF_WIDTH).any(-1)
    return -de - (coll | off).float()


def gae(r, v, gamma, lam):
    b, t = r.shape
    adv = torch.zeros_like(r)
    nxt = torch.zeros(b)
    for k in reversed(range(t)):
        nv = v[:, k + 1] if k + 1 < t else torch.zeros(b)
        delta = r[:, k] + gamma * nv - v[:, k]
        nxt = delta + gamma * lam * nxt
        adv[:, k] = nxt
    return adv, adv + v


def rl_loss(c, planner, old, bt, gen):
    pred = frozen_predictions(planner, bt)
    b = bt["mode"].shape[0]
    rk = draw_route_keep(c, b, gen)
    sel = selector_loss(c, planner, bt, rk)
    spec = positive_spec(c, bt, rk)
    noise = torch.randn(b, c.horizon, 3, generator=gen)
    with torch.no_grad():
        views, outs, actions, poses = rollout(c, old.generator, bt, pred, spec, noise)
        logp = torch.stack([log_prob(a, o[0], o[1]) for a, o in zip(actions, outs)], 1)
        values = torch.stack([o[2] for o in outs], 1)
        rew = rewards(c, bt, pred, poses)
        adv, ret = gae(rew, values, c.gamma, c.lam)
        adv = (adv - adv.mean()) / adv.std(unbiased=False).clamp_min(1e-6)
    # pi on all B x T' views at once, step-major (x = t * B + s), as carp's ppo_loss.
    cat = lambda k: torch.cat([v[k] for v in views], 0)
    view = dict(batch_idx=cat("batch_idx"), route_idx=cat("route_idx"), ego_pose=cat("ego_pose"),
                ego_vel=cat("ego_vel"), agent_pose=cat("agent_pose"), agent_vel=cat("agent_vel"))
    rep = lambda t: t.repeat(c.horizon)
    sc = Scene(bt)
    mean, log_std, value = planner.generator.step(sc, view, rep(spec["lon"]), rep(spec["route_keep"]),
                                                  rep(spec["hist_keep"]))
    a = torch.cat(actions, 0)
    lp_new = log_prob(a, mean, log_std)
    tm = lambda t: t.transpose(0, 1).reshape(-1)  # [B, T'] -> step-major
    ratio = (lp_new - tm(logp)).exp()
    A = tm(adv)
    policy = -torch.minimum(ratio * A, ratio.clamp(1 - c.clip, 1 + c.clip) * A).mean()
    vloss = ((value - tm(ret)) ** 2).mean()
    ent = (log_std + 0.5 + HALF_LN_2PI).sum(1).mean()
    return sel + c.w_policy * policy + c.w_value * vloss - c.w_entropy * ent


# ----------------------------------------------------------------------------- data


def synthetic_batch(c, size, seed):
    """A straight three-lane road like carp's testkit::synthetic_batch (own RNG)."""
    g = torch.Generator().manual_seed(seed)
    u = lambda lo, hi, *s: lo + (hi - lo) * torch.rand(*s, generator=g)
    lane_y = lambda i: [0.0, LANE_WIDTH, -LANE_WIDTH][i % 3] + (i // 3) * 100.0
    B = size
    hs, fs = 0.1, c.dt
    horizon = c.t * fs
    bt = {}
    v = u(2.0, 10.0, B)
    n_routes = torch.randint(1, c.l + 1, (B,), generator=g)
    lat = (torch.rand(B, generator=g) * n_routes).long()
    ty = torch.tensor([lane_y(int(k)) for k in lat])
    tk = (torch.arange(c.h1) - (c.h1 - 1)) * hs
    eh = torch.zeros(B, c.h1, D_A)
    eh[..., 0] = v.view(B, 1) * tk
    eh[..., 2] = 1.0
    eh[..., 4] = v.view(B, 1)
    eh[..., 6], eh[..., 7] = 4.0, 2.0
    eh[..., 8] = tk
    eh[..., 9] = 1.0
    bt["ego_history"], bt["ego_history_valid"] = eh, torch.ones(B, c.h1)
    tf = (torch.arange(c.t) + 1) * fs
    frac = (tf / horizon).clamp_max(1.0)
    ef = torch.stack([v.view(B, 1) * tf, ty.view(B, 1) * frac,
                      torch.atan2(ty / horizon, v).view(B, 1).expand(B, c.t)], 2)
    bt["ego_future"], bt["ego_future_valid"] = ef, torch.ones(B, c.t)
    n_valid = max(min(c.n - 1, c.n), 1)
    ay = torch.tensor([lane_y(1 + i % 2) for i in range(c.n)]).view(1, c.n) + u(-0.3, 0.3, B, c.n)
    x0, sp = u(-20.0, 40.0, B, c.n), u(0.0, 12.0, B, c.n)
    ag = torch.zeros(B, c.n, c.h1, D_A)
    ag[..., 0] = x0.unsqueeze(2) + sp.unsqueeze(2) * tk
    ag[..., 1] = ay.unsqueeze(2)
    ag[..., 2] = 1.0
    ag[..., 4] = sp.unsqueeze(2)
    ag[..., 6], ag[..., 7] = 4.0, 2.0
    ag[..., 8] = tk
    valid = torch.zeros(B, c.n)
    valid[:, :n_valid] = 1.0
    ag = ag * valid.view(B, c.n, 1, 1)
    bt["agents"], bt["agents_valid"] = ag, valid.view(B, c.n, 1).expand(B, c.n, c.h1).contiguous()
    af = torch.stack([x0.unsqueeze(2) + sp.unsqueeze(2) * tf, ay.unsqueeze(2).expand(B, c.n, c.t),
                      torch.zeros(B, c.n, c.t)], 3) * valid.view(B, c.n, 1, 1)
    bt["agents_future"], bt["agents_future_valid"] = af, valid.view(B, c.n, 1).expand(B, c.n, c.t).contiguous()
    st = torch.zeros(B, c.s, D_A)
    st[..., 0] = u(0.0, 40.0, B, c.s)
    st[..., 1] = torch.tensor([8.0 if i % 2 == 0 else -8.0 for i in range(c.s)])
    st[..., 2], st[..., 6], st[..., 7], st[..., 9] = 1.0, 1.0, 1.0, 4.0
    bt["static"], bt["static_valid"] = st, torch.ones(B, c.s)
    px = -20.0 + 100.0 * torch.arange(c.np_) / max(c.np_ - 1, 1)

    def pts(y, hd, cat, on_route):
        o = torch.zeros(c.np_, D_M)
        o[:, 0], o[:, 1], o[:, 2], o[:, 3] = px, y, math.cos(hd), math.sin(hd)
        o[:, 4], o[:, 5], o[:, 6], o[:, 7], o[:, 8] = 15.0, cat, 3.0, on_route, 1.0
        return o

    lanes = torch.stack([torch.cat([pts(lane_y(m) + off, 0.0, 0.0, 1.0) for off in
                                    (0.0, LANE_WIDTH / 2, -LANE_WIDTH / 2)], 1) for m in range(c.m)])
    bt["lanes"] = lanes.unsqueeze(0).expand(B, -1, -1, -1).contiguous()
    bt["lanes_pv"] = torch.ones(B, c.m, c.np_)
    a = 2 * math.pi * torch.arange(c.np_) / c.np_
    polys = torch.zeros(c.p, c.np_, D_M)
    for p in range(c.p):
        polys[p, :, 0] = 15.0 + 30.0 * p + 2.0 * torch.cos(a)
        polys[p, :, 1] = ROAD_HALF_WIDTH * torch.sin(a)
        polys[p, :, 2], polys[p, :, 3] = torch.cos(a + math.pi / 2), torch.sin(a + math.pi / 2)
        polys[p, :, 4], polys[p, :, 5], polys[p, :, 6], polys[p, :, 8] = 15.0, 1.0, 3.0, 1.0
    bt["polygons"] = polys.unsqueeze(0).expand(B, -1, -1, -1).contiguous()
    bt["polygons_pv"] = torch.ones(B, c.p, c.np_)
    routes = torch.zeros(B, c.l, c.r, D_M)
    rvalid = (torch.arange(c.l).view(1, c.l) < n_routes.view(B, 1)).float()
    for k in range(c.l):
        routes[:, k, :, 0] = torch.arange(c.r) * 1.5
        routes[:, k, :, 1] = lane_y(k)
        routes[:, k, :, 2], routes[:, k, :, 4], routes[:, k, :, 6] = 1.0, 15.0, 3.0
        routes[:, k, :, 7], routes[:, k, :, 8] = 1.0, 1.0
    bt["routes"] = routes * rvalid.view(B, c.l, 1, 1)
    bt["routes_pv"] = rvalid.view(B, c.l, 1).expand(B, c.l, c.r).contiguous()
    lon = ((v * horizon / 120.0 * c.lon).long()).clamp_max(c.lon - 1)
    bt["mode_lat"], bt["mode_lon"], bt["mode"] = lat, lon, lat * c.lon + lon
    return bt


# ----------------------------------------------------------------------------- bench


def count(module):
    return sum(p.numel() for p in module.parameters())


def bench(c, stage, batch, steps, seed):
    torch.manual_seed(seed)
    planner = Planner(c)
    old = copy.deepcopy(planner).eval()
    for p in old.parameters():
        p.requires_grad_(False)
    opt = torch.optim.AdamW(planner.parameters(), lr=c.lr, betas=(0.9, 0.999), eps=1e-8,
                            weight_decay=c.weight_decay)
    bt = synthetic_batch(c, batch, 1)
    gen = torch.Generator().manual_seed(seed)
    losses = []

    def one():
        planner.train()
        opt.zero_grad(set_to_none=True)
        loss = il_loss(c, planner, bt, gen) if stage == "il" else rl_loss(c, planner, old, bt, gen)
        loss.backward()
        opt.step()
        losses.append(float(loss))

    one()  # warm-up, as carp's bench_throughput
    t0 = time.perf_counter()
    for _ in range(max(steps, 1)):
        one()
    dt = time.perf_counter() - t0
    return batch * max(steps, 1) / dt, losses


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--d-model", type=int, default=256, help="width D (small.yaml: 64)")
    ap.add_argument("--layers", type=int, default=3, help="Transformer layers (small.yaml: 1)")
    ap.add_argument("--heads", type=int, default=8, help="attention heads (small.yaml: 4)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--params-only", action="store_true")
    ap.add_argument("--flops", action="store_true", help="also count FLOPs of one IL step")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    c = Cfg()
    c.d, c.layers, c.heads = a.d_model, a.layers, a.heads
    p = Planner(c)
    parts = {k: count(getattr(p, k)) for k in ("transition", "selector", "generator")}
    total = count(p)
    out = {"params_total": total, **{f"params_{k}": v for k, v in parts.items()},
           "torch": torch.__version__, "threads": torch.get_num_threads()}
    if not a.params_only:
        if a.flops:
            from torch.utils.flop_counter import FlopCounterMode

            bt = synthetic_batch(c, a.batch, 1)
            opt_p = Planner(c)
            with FlopCounterMode(display=False) as fc:
                il_loss(c, opt_p, bt, torch.Generator().manual_seed(0)).backward()
            out["il_gflop_per_sample"] = fc.get_total_flops() / a.batch / 1e9
        out["il_samples_per_s"], out["il_losses"] = bench(c, "il", a.batch, a.steps, 0)
        out["rl_samples_per_s"], out["rl_losses"] = bench(c, "rl", a.batch, a.steps, 0)
    out["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    if a.json:
        print(json.dumps(out))
    else:
        print(f"torch reference: {total:,} parameters "
              f"(transition {parts['transition']:,}, selector {parts['selector']:,}, "
              f"generator {parts['generator']:,}); torch {out['torch']}, {out['threads']} threads")
        if not a.params_only:
            if "il_gflop_per_sample" in out:
                print(f"torch IL GFLOP per sample (forward + backward): {out['il_gflop_per_sample']:.2f}")
            print(f"torch IL (samples/s, D={c.d}, batch {a.batch}) {out['il_samples_per_s']:10.2f}")
            print(f"torch RL (samples/s, D={c.d}, batch {a.batch}) {out['rl_samples_per_s']:10.2f}")
        print(f"torch peak RSS {out['peak_rss_bytes'] / 2**30:.2f} GiB")


if __name__ == "__main__":
    sys.exit(main())
