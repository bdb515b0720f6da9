"""The DreamCell: world encoder, language encoder, subgoal decoder, world predictor,
image decoder, subgoal-recovery classifier, actor, the auxiliary block-pose head
(keypoints) and the referent resolver (which block the instruction means).

Shapes (B: batch): observations (B, 4, S, S) normalised RGB + depth; joints (B, 8)
normalised; tokens (B, T) int64 (0 = padding); latent z (B, C, S/4, S/4); a subgoal
G is the concatenation of three one-hots (B, 3 * K) with K = 5 (verb; to_obj and
with_obj over the four colours and "none").
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F

from dreamplan.sim.camera import CAMERA_VECTOR_DIM as CAMERA_DIM
from dreamplan.tasks import SUBGOAL_CLASSES as K  # classes per subgoal head
from dreamplan.training.frames import POS_CENTER, POS_SCALE
from torch import nn

__all__ = ["DreamCellConfig", "DreamCell", "LSTMCellSliced", "Referents", "coords", "relations", "unproject"]

G_DIM = 3 * K
DEPTH_CENTER_M = 0.75  #: centre of the keypoint depth range along the optical axis [m]
DEPTH_RANGE_M = 0.45  #: half-width of that range [m] (0.30 - 1.20 m)


@dataclass
class DreamCellConfig:
    vocab_size: int
    image_size: int = 96
    embed: int = 64
    lang_hidden: int = 128
    z_ch: int = 32
    enc_ch: int = 64
    dec_hidden: int = 256
    pred_ch: int = 32
    bottleneck: int = 16
    actor_ch: int = 32
    actor_hidden: int = 128
    dropout: float = 0.1
    horizon: int = 15  #: subgoals the plan decoder emits: three placements of five
    end_of_plan: bool = True  #: the decoder predicts where the plan ends (to_obj "none"; departure, docs/model.md)
    spatial_actor: bool = True  #: per-colour keypoint (soft-argmax) readout (departure; see docs/model.md)
    plan_keypoints: bool = True  #: the subgoal decoder also reads the block keypoints (departure)
    referents: bool = True  #: relational referent resolver for pick and place (departure; needs plan_keypoints)
    camera_geometry: bool = True  #: block positions from keypoint pixels + depth through the known camera (departure)

    def as_dict(self) -> dict:
        return asdict(self)


def coords(n: int, device=None) -> torch.Tensor:
    """(1, 2, n, n) pixel-centre coordinates in [-1, 1] (x then y)."""
    r = (torch.arange(n, dtype=torch.float32, device=device) + 0.5) / n * 2 - 1
    yy, xx = torch.meshgrid(r, r, indexing="ij")
    return torch.stack([xx, yy])[None]


class LSTMCellSliced(nn.Module):
    """An LSTM cell whose gates are split by slicing (exports to ONNX cleanly)."""

    def __init__(self, n_in: int, n_hidden: int) -> None:
        super().__init__()
        self.n = n_hidden
        self.ih = nn.Linear(n_in, 4 * n_hidden)
        self.hh = nn.Linear(n_hidden, 4 * n_hidden, bias=False)

    def forward(self, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        g = self.ih(x) + self.hh(h)
        n = self.n
        i, f, o, u = (
            torch.sigmoid(g[:, :n]),
            torch.sigmoid(g[:, n : 2 * n]),
            torch.sigmoid(g[:, 2 * n : 3 * n]),
            torch.tanh(g[:, 3 * n :]),
        )
        c = f * c + i * u
        return o * torch.tanh(c), c


class Encoder(nn.Module):
    """(W0, Wt, joints) -> z (B, z_ch, S/4, S/4)."""

    def __init__(self, cfg: DreamCellConfig) -> None:
        super().__init__()
        e = cfg.enc_ch
        self.c1 = nn.Conv2d(8, 32, 5, stride=2, padding=2)
        self.c2 = nn.Conv2d(32 + 2, e, 3, stride=2, padding=1)
        self.joints = nn.Linear(8, e)
        self.c3 = nn.Conv2d(e + 2, e, 3, padding=1)
        self.c4 = nn.Conv2d(e, cfg.z_ch, 1)
        self.register_buffer("xy_half", coords(cfg.image_size // 2), persistent=False)
        self.register_buffer("xy_quarter", coords(cfg.image_size // 4), persistent=False)

    def forward(self, obs0: torch.Tensor, obst: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
        b = obs0.shape[0]
        x = F.relu(self.c1(torch.cat([obs0, obst], 1)))
        x = torch.cat([x, self.xy_half.expand(b, -1, -1, -1)], 1)
        x = F.relu(self.c2(x) + self.joints(joints)[:, :, None, None])
        x = torch.cat([x, self.xy_quarter.expand(b, -1, -1, -1)], 1)
        x = F.relu(self.c3(x))
        return self.c4(x)


class Decoder(nn.Module):
    """z -> predicted normalised RGB + depth (B, 4, S/2, S/2): 5x5 convs, bilinear upsampling."""

    def __init__(self, cfg: DreamCellConfig) -> None:
        super().__init__()
        self.c1 = nn.Conv2d(cfg.z_ch, 16, 5, padding=2)
        self.c2 = nn.Conv2d(16, 8, 5, padding=2)
        self.c3 = nn.Conv2d(8, 4, 5, padding=2)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        x = F.relu(self.c1(z))
        x = F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
        x = F.relu(self.c2(x))
        return self.c3(x)


class Predictor(nn.Module):
    """z_{t+1} = z_t + dz(z_t, G_t), G tiled onto the map, with a bottleneck inside."""

    def __init__(self, cfg: DreamCellConfig) -> None:
        super().__init__()
        p = cfg.pred_ch
        self.c1 = nn.Conv2d(cfg.z_ch + G_DIM, p, 3, padding=1)
        self.c2 = nn.Conv2d(p, cfg.bottleneck, 3, padding=1)
        self.c3 = nn.Conv2d(cfg.bottleneck, p, 3, padding=1)
        self.c4 = nn.Conv2d(p, cfg.z_ch, 1)

    def forward(self, z: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        gt = g[:, :, None, None].expand(-1, -1, z.shape[2], z.shape[3])
        x = F.relu(self.c1(torch.cat([z, gt], 1)))
        x = F.relu(self.c2(x))
        x = F.relu(self.c3(x))
        return z + self.c4(x)


class Language(nn.Module):
    """Word embeddings (64-d) -> LSTM; the hidden state after the last word is L."""

    def __init__(self, cfg: DreamCellConfig) -> None:
        super().__init__()
        self.embed = nn.Embedding(cfg.vocab_size, cfg.embed, padding_idx=0)
        self.cell = LSTMCellSliced(cfg.embed, cfg.lang_hidden)
        self.n = cfg.lang_hidden

    def forward(self, tokens: torch.Tensor, states: bool = False):
        """L (B, 128); with ``states`` also every word's hidden state (B, T, 128) and the
        word mask (B, T) (1 for a word, 0 for padding)."""
        b, t = tokens.shape
        e = self.embed(tokens)
        mask = (tokens > 0).float()
        h = e.new_zeros(b, self.n)
        c = e.new_zeros(b, self.n)
        hs = []
        # the cell holds its state over padding, so the steps after the batch's last word
        # change nothing: they are skipped and their states are the last one (bitwise the
        # same results, fewer steps; a traced graph keeps every step)
        n = t if torch.jit.is_tracing() else _words_to_run(mask)
        for k in range(n):
            h2, c2 = self.cell(e[:, k], h, c)
            m = mask[:, k : k + 1]
            h = m * h2 + (1 - m) * h
            c = m * c2 + (1 - m) * c
            hs.append(h)
        hs += [h] * (t - n)
        return (h, torch.stack(hs, 1), mask) if states else h


def _words_to_run(mask: torch.Tensor) -> int:
    """1 + the last column of a (B, T) word mask holding a word in any row (0 for none)."""
    cols = torch.nonzero(mask.any(0))
    return int(cols[-1]) + 1 if len(cols) else 0


class SubgoalDecoder(nn.Module):
    """[L ; flattened z] -> initial state; an LSTM emits (verb, to_obj, with_obj) per step.

    Each step's prediction is fed back re-embedded by the transposed head matrices
    (tied weights), averaged over the three heads.
    """

    def __init__(self, cfg: DreamCellConfig) -> None:
        super().__init__()
        q = cfg.image_size // 8
        self.squeeze = nn.Conv2d(cfg.z_ch, 8, 3, stride=2, padding=1)
        self.init = nn.Linear(8 * q * q + cfg.lang_hidden, 2 * cfg.dec_hidden)
        self.cell = LSTMCellSliced(cfg.dec_hidden, cfg.dec_hidden)
        self.heads = nn.ModuleList([nn.Linear(cfg.dec_hidden, K) for _ in range(3)])
        self.start = nn.Parameter(torch.zeros(cfg.dec_hidden))
        self.n = cfg.dec_hidden

    def initial(
        self, z: torch.Tensor, lang: torch.Tensor, extra: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(h, c, x) to start decoding; ``extra`` (B, 2H) is added before the tanh."""
        s = F.relu(self.squeeze(z)).flatten(1)
        pre = self.init(torch.cat([s, lang], 1))
        hc = torch.tanh(pre if extra is None else pre + extra)
        return hc[:, : self.n], hc[:, self.n :], self.start.expand(z.shape[0], -1)

    def embed(self, g: torch.Tensor) -> torch.Tensor:
        """Tied re-embedding of a (B, 15) subgoal (one-hots or probabilities)."""
        parts = [g[:, k * K : (k + 1) * K] @ self.heads[k].weight for k in range(3)]
        return (parts[0] + parts[1] + parts[2]) / 3.0

    def step(self, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor):
        """One decoder step: input (B, H) -> logits (B, 3, K), new h, c."""
        h, c = self.cell(x, h, c)
        logits = torch.stack([head(h) for head in self.heads], 1)
        return logits, h, c


class Recovery(nn.Module):
    """C_G: which subgoal is z the result of? (verb + "start", to_obj, with_obj)."""

    def __init__(self, cfg: DreamCellConfig) -> None:
        super().__init__()
        self.c = nn.Conv2d(cfg.z_ch, 32, 3, stride=2, padding=1)
        self.out = nn.Linear(32, 3 * (K + 1))

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        x = F.relu(self.c(z)).mean((2, 3))
        return self.out(x).view(-1, 3, K + 1)


class Keypoints(nn.Module):
    """Where is each block? Per-colour spatial soft-argmax on z (a sub-pixel readout).

    Returns image coordinates uv (B, 4, 2) in [-1, 1], the features attended at each
    keypoint (B, 4, F) and each block's position (B, 4, 3) in normalised units
    ((p - POS_CENTER) / POS_SCALE), colours in COLOURS order. Trained by the
    auxiliary block-pose loss; the actor reads it.
    """

    def __init__(self, cfg: DreamCellConfig) -> None:
        super().__init__()
        a = cfg.actor_ch
        self.c1 = nn.Conv2d(cfg.z_ch + 2, a, 3, padding=1)
        self.c2 = nn.Conv2d(a, a, 3, padding=1)
        self.heat = nn.Conv2d(a, 4, 1)
        self.geometry = cfg.camera_geometry
        if self.geometry:
            self.depth = nn.Sequential(nn.Linear(2 + a + CAMERA_DIM, 64), nn.ReLU(), nn.Linear(64, 1))
            self.register_buffer("pos_center", torch.as_tensor(POS_CENTER), persistent=False)
            self.register_buffer("pos_scale", torch.as_tensor(POS_SCALE), persistent=False)
        else:
            self.xyz = nn.Sequential(nn.Linear(2 + a, 64), nn.ReLU(), nn.Linear(64, 3))
        self.register_buffer("xy", coords(cfg.image_size // 4), persistent=False)

    def forward(
        self, z: torch.Tensor, cam: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``cam`` (B, CAMERA_DIM): the camera (see :func:`unproject`), needed with
        ``camera_geometry``."""
        b = z.shape[0]
        x = F.relu(self.c1(torch.cat([z, self.xy.expand(b, -1, -1, -1)], 1)))
        x = F.relu(self.c2(x))
        p = torch.softmax(self.heat(x).flatten(2), -1)  # (B, 4, N)
        uv = p @ self.xy.flatten(2)[0].T  # (B, 4, 2)
        feat = torch.einsum("bkn,bcn->bkc", p, x.flatten(2))
        return uv, feat, self.position(uv, feat, cam)

    def position(self, uv: torch.Tensor, feat: torch.Tensor, cam: torch.Tensor | None) -> torch.Tensor:
        """Block positions (B, 4, 3), normalised units, from keypoints uv (B, 4, 2) and their
        features (B, 4, F): an MLP, or with ``camera_geometry`` a depth along the optical
        axis [m] (an MLP of uv, features and the camera) unprojected through the camera."""
        if not self.geometry:
            return self.xyz(torch.cat([uv, feat], -1))
        if cam is None:
            raise ValueError("this model places blocks through the camera: give the camera vector")
        c = cam[:, None, :].expand(-1, uv.shape[1], -1)
        d = DEPTH_CENTER_M + DEPTH_RANGE_M * torch.tanh(self.depth(torch.cat([uv, feat, c], -1)))  # (B, 4, 1)
        return (unproject(uv, d, cam) - self.pos_center) / self.pos_scale


def unproject(uv: torch.Tensor, depth: torch.Tensor, cam: torch.Tensor) -> torch.Tensor:
    """World points (B, N, 3) [m] of image points uv (B, N, 2) in [-1, 1] (x right, y
    down; a square image) at ``depth`` (B, N, 1) [m] along the optical axis, seen by the
    camera ``cam`` (B, 13): position (3), rotation (3 x 3 row-major; columns: the
    camera's x right, y up and z backwards axes in the world) and tan(fovy / 2)."""
    t = cam[:, 12:13, None]  # (B, 1, 1)
    ray = torch.cat([uv[..., :1] * t, -uv[..., 1:2] * t, -torch.ones_like(uv[..., :1])], -1)  # camera frame, z = -1
    rot = cam[:, 3:12].reshape(-1, 3, 3)
    return cam[:, None, :3] + (ray * depth) @ rot.transpose(1, 2)


REL_TAU_X = 0.04  #: [image half-widths] = 2 % of the image width
REL_TAU_D = 0.01  #: [m]


def relations(uv: torch.Tensor, dist: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Soft pairwise order of the blocks: ``right[b, c, o]`` ~ 1 where block c appears
    right of block o in the image, ``far[b, c, o]`` ~ 1 where c is farther from the robot.

    uv (B, 4, 2) image coordinates in [-1, 1]; dist (B, 4) [m]. Both (B, 4, 4); the
    diagonal is 0.5. The temperatures (2 % of the image width, 1 cm) are below the
    margins a person needs to call a block "leftmost" or "farther" (6 %, 4 cm).
    """
    x = uv[..., 0]
    right = torch.sigmoid((x[:, :, None] - x[:, None, :]) / REL_TAU_X)
    far = torch.sigmoid((dist[:, :, None] - dist[:, None, :]) / REL_TAU_D)
    return right, far


class Referents(nn.Module):
    """Which block does the instruction mean to pick up, and which to place it on?

    A relational pointer over the four blocks (departure; see docs/model.md).

    * Language side: for each role (pick, place) an attention over the words' LSTM
      states pools a role vector q_r (:meth:`attend`), so the phrase that names a role's
      block ("the rightmost cube") reaches it directly, wherever it stands in the sentence.
    * Scene side: each block is described by its colour, its soft order against every
      other block (left/right in the image, nearer/farther from the robot,
      :func:`relations`) and how many blocks lie on each side of it; an MLP turns that
      into a feature vector.
    * Score: the role's query (an MLP of [q_r ; L]) weighs the block's features (bilinear).
      The place features also see the pick distribution, so "the rightmost of the other
      blocks" and "the other warm block" can be expressed.

    :meth:`forward` returns logits (B, 2, 4): [pick, place] over the colours in COLOURS
    order. Trained by the decoder's loss and a direct cross-entropy on the demonstrated
    (pick, place).
    """

    N_PICK = 4 + 8 + 4  #: colour one-hot, pairwise order (right, far), side counts
    N_PLACE = N_PICK + 4 + 1 + 5  #: + the pick distribution, own pick probability, counts among non-picks

    def __init__(self, cfg: DreamCellConfig, width: int = 128) -> None:
        super().__init__()
        n = cfg.lang_hidden
        self.attention = nn.Sequential(nn.Linear(n, 64), nn.Tanh(), nn.Linear(64, 2))
        self.pick_feat = nn.Sequential(nn.Linear(self.N_PICK, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU())
        self.place_feat = nn.Sequential(nn.Linear(self.N_PLACE, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU())
        self.pick_query = nn.Sequential(nn.Linear(2 * n, width), nn.ReLU(), nn.Linear(width, width))
        self.place_query = nn.Sequential(nn.Linear(2 * n, width), nn.ReLU(), nn.Linear(width, width))
        self.register_buffer("colour", torch.eye(4)[None], persistent=False)
        self.register_buffer("off_diag", (1 - torch.eye(4))[None], persistent=False)
        self.width = width

    def attend(self, states: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Role vectors (B, 2, 128) from word states (B, T, 128) and word mask (B, T)."""
        a = self.attention(states) + (mask[..., None] - 1) * 1e9  # (B, T, 2); padding excluded
        return torch.einsum("btr,btn->brn", torch.softmax(a, 1), states)

    def forward(self, uv: torch.Tensor, dist: torch.Tensor, roles: torch.Tensor, lang: torch.Tensor) -> torch.Tensor:
        """uv (B, 4, 2), dist (B, 4) [m] of the blocks; role vectors (B, 2, 128); L (B, 128)."""
        b = uv.shape[0]
        right, far = relations(uv, dist)
        od = self.off_diag
        counts = torch.stack(
            [(right * od).sum(-1), ((1 - right) * od).sum(-1), (far * od).sum(-1), ((1 - far) * od).sum(-1)], -1
        )  # (B, 4, 4): blocks left of c, ...
        base = torch.cat([self.colour.expand(b, -1, -1), right, far, counts], -1)  # (B, 4, N_PICK)
        q_pick = self.pick_query(torch.cat([roles[:, 0], lang], 1))
        q_place = self.place_query(torch.cat([roles[:, 1], lang], 1))
        pick = (self.pick_feat(base) * q_pick[:, None]).sum(-1) / self.width**0.5  # (B, 4)
        p = torch.softmax(pick, -1)
        keep = (1 - p)[:, None, :] * od  # (B, 4, 4): weight of block o as a non-pick competitor of c
        excl = torch.stack(
            [
                (right * keep).sum(-1),
                ((1 - right) * keep).sum(-1),
                (far * keep).sum(-1),
                ((1 - far) * keep).sum(-1),
                keep.sum(-1),
            ],
            -1,
        )  # (B, 4, 5)
        place_in = torch.cat([base, p[:, None, :].expand(-1, 4, -1), p[..., None], excl], -1)
        place = (self.place_feat(place_in) * q_place[:, None]).sum(-1) / self.width**0.5
        return torch.stack([pick, place], 1)


class Actor(nn.Module):
    """(z, G) -> end-effector goal (B, 8): position in normalised units, unit
    quaternion, gripper in (0, 1). Per-verb outputs selected by the verb.

    With ``spatial_actor`` (default) it reads the keypoint of the block G names
    (to_obj): its position, image coordinates and features, and adds a per-verb
    correction. Without, it is the published design: convs, a dense layer, tanh.
    """

    def __init__(self, cfg: DreamCellConfig, keypoints: Keypoints) -> None:
        super().__init__()
        a = cfg.actor_ch
        self.spatial = cfg.spatial_actor
        self.kp = [keypoints]  # shared with the pose loss; a list keeps it out of this module's parameters
        n = cfg.image_size // 4
        self.geometry = cfg.camera_geometry
        if self.spatial:
            n_in = 3 + 2 + a + G_DIM + (CAMERA_DIM if self.geometry else 0)
        else:
            self.c1 = nn.Conv2d(cfg.z_ch + G_DIM + 2, a, 3, padding=1)
            self.c2 = nn.Conv2d(a, a, 3, stride=2, padding=1)
            self.c3 = nn.Conv2d(a, a, 3, stride=2, padding=1)
            n_in = a * (n // 4) ** 2 + G_DIM
            self.register_buffer("xy", coords(n), persistent=False)
        self.fc = nn.Linear(n_in, cfg.actor_hidden)
        self.drop = nn.Dropout(cfg.dropout)
        self.out = nn.Linear(cfg.actor_hidden, K * 8)

    def forward(
        self,
        z: torch.Tensor,
        g: torch.Tensor,
        kp: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
        cam: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Goal (B, 8) for latent z (B, C, S/4, S/4) and subgoal g (B, 15). ``kp``: the
        keypoints of z (:class:`Keypoints` output) when already computed; the spatial
        actor computes them otherwise (the dense actor ignores it). ``cam`` (B, 13): the
        camera, with ``camera_geometry``."""
        b, _, h, w = z.shape
        verb = g[:, :K]
        if self.spatial:
            uv, feat, pos = self.kp[0](z, cam) if kp is None else kp
            to = g[:, K : K + 4, None]  # one-hot over the four colours
            sel_pos = (pos * to).sum(1)
            v = torch.cat([sel_pos, (uv * to).sum(1), (feat * to).sum(1), g] + ([cam] if self.geometry else []), 1)
        else:
            gt = g[:, :, None, None].expand(-1, -1, h, w)
            x = F.relu(self.c1(torch.cat([z, gt, self.xy.expand(b, -1, -1, -1)], 1)))
            x = F.relu(self.c3(F.relu(self.c2(x))))
            v = torch.cat([x.flatten(1), g], 1)
        y = self.out(self.drop(F.relu(self.fc(v)))).view(b, K, 8)
        y = (y * verb[:, :, None]).sum(1)
        pos_out = sel_pos + y[:, :3] if self.spatial else torch.tanh(y[:, :3])
        quat = y[:, 3:7] / (y[:, 3:7].norm(dim=1, keepdim=True) + 1e-8)
        grip = torch.sigmoid(y[:, 7:8])
        return torch.cat([pos_out, quat, grip], 1)


class DreamCell(nn.Module):
    """All parts together. The runtime calls the parts one by one (see export)."""

    def __init__(self, cfg: DreamCellConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = Encoder(cfg)
        self.decoder = Decoder(cfg)
        self.predictor = Predictor(cfg)
        self.language = Language(cfg)
        self.subgoals = SubgoalDecoder(cfg)
        self.recovery = Recovery(cfg)
        self.keypoints = Keypoints(cfg)
        self.actor = Actor(cfg, self.keypoints)
        self.register_buffer("pos_center", torch.as_tensor(POS_CENTER), persistent=False)
        self.register_buffer("pos_scale", torch.as_tensor(POS_SCALE), persistent=False)
        if cfg.plan_keypoints:
            # built from its own random stream so that every other part starts, and stage 1
            # trains, exactly as without it
            with torch.random.fork_rng():
                torch.manual_seed(7919)
                n_ctx = 24 + cfg.lang_hidden + (8 if cfg.referents else 0)
                self.plan_context = nn.Sequential(nn.Linear(n_ctx, 256), nn.ReLU(), nn.Linear(256, 2 * cfg.dec_hidden))
                if cfg.referents:
                    self.referents = Referents(cfg)

    @property
    def lang_dim(self) -> int:
        """Width of the instruction vector of :meth:`encode_language`."""
        return self.cfg.lang_hidden * (3 if self.cfg.referents else 1)

    def encode_language(self, tokens: torch.Tensor) -> torch.Tensor:
        """Tokens (B, T) -> instruction vector (B, lang_dim): L, then with ``referents``
        the pick and place role vectors."""
        if not self.cfg.referents:
            return self.language(tokens)
        lang, states, mask = self.language(tokens, states=True)
        return torch.cat([lang, self.referents.attend(states, mask).flatten(1)], 1)

    def plan_initial(
        self,
        z: torch.Tensor,
        lang: torch.Tensor,
        z0: torch.Tensor | None = None,
        kp0: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None,
        cam: torch.Tensor | None = None,
    ):
        """The subgoal decoder's initial (h, c, x) and the referent logits (B, 2, 4) or None.

        ``lang`` comes from :meth:`encode_language`. ``z`` is the latent the plan starts
        from; ``z0`` (default ``z``) that of the scene the instruction describes (the first
        observation, both images equal). With ``plan_keypoints`` the blocks' keypoints in
        ``z0`` (image coordinates (4, 2), normalised positions (4, 3) and distances from
        the robot (4,)), L and, with ``referents``, the pick and place distributions pass
        through an MLP whose output is added to the initial state. ``kp0``: the keypoints
        of ``z0`` when already computed (the fused export shares them with the actor).
        ``cam`` (B, 13): the camera, with ``camera_geometry``.
        """
        n = self.cfg.lang_hidden
        L = lang[:, :n]
        if not self.cfg.plan_keypoints:
            return (*self.subgoals.initial(z, L), None)
        uv, _, pos = self.keypoints(z if z0 is None else z0, cam) if kp0 is None else kp0
        dist = (self.pos_center[:2] + self.pos_scale[:2] * pos[..., :2]).norm(dim=-1)  # [m] from the base
        parts = [uv.flatten(1), pos.flatten(1), dist, L]
        roles = None
        if self.cfg.referents:
            roles = self.referents(uv, dist, lang[:, n:].reshape(-1, 2, n), L)
            parts.append(torch.softmax(roles, -1).flatten(1))
        ctx = self.plan_context(torch.cat(parts, 1))
        return (*self.subgoals.initial(z, L, ctx), roles)

    def decode_plan(
        self,
        z: torch.Tensor,
        tokens: torch.Tensor,
        teacher: torch.Tensor | None = None,
        z0: torch.Tensor | None = None,
        with_roles: bool = False,
        cam: torch.Tensor | None = None,
    ):
        """Subgoal logits (B, H, 3, K); ``teacher`` (B, H, 15) feeds true subgoals back.

        ``z0``, ``cam``: see :meth:`plan_initial`. With ``with_roles`` also the referent logits.
        """
        h, c, x, roles = self.plan_initial(z, self.encode_language(tokens), z0, cam=cam)
        out = []
        for k in range(self.cfg.horizon):
            logits, h, c = self.subgoals.step(x, h, c)
            out.append(logits)
            if teacher is not None:
                g = teacher[:, k]
            else:
                g = torch.cat([F.one_hot(logits[:, j].argmax(-1), K).float() for j in range(3)], 1)
            x = self.subgoals.embed(g)
        logits = torch.stack(out, 1)
        return (logits, roles) if with_roles else logits
