"""Training of SR-LSTM and the vanilla LSTM on a leave-one-out split, with checkpoints and resume."""

from __future__ import annotations

import copy
import json
import math
import os
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from ecas_mj.data import split_test_dt
from ecas_mj.prediction.windows import WindowBatch, load_split
from ecas_mj.prediction.metrics import ade, fde
from ecas_mj.prediction.sr_lstm import SRLSTM, SRLSTMConfig

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
MODELS = {"sr-lstm": 2, "lstm": 0}  # model name -> refinement passes


@dataclass(frozen=True)
class TrainConfig:
    """How one model is trained (official values where the official code has them)."""

    model: str = "sr-lstm"  # "sr-lstm" (2 refinement passes) or "lstm" (none)
    split: str = "zara1"  # leave-one-out split; trains on its train files, picks on its val files
    epochs: int = 8  # passes over the (sub-sampled) training windows (val ADE plateaus by epoch 5-7)
    batch_agents: int = 128  # windows are packed into a batch until it holds this many agents
    lr: float = 1.5e-3  # Adam learning rate (official)
    lr_final: float = 1.5e-4  # cosine decay of the learning rate to this over the epochs
    grad_clip: float = 1.0  # gradient-norm clipping (official)
    obs_loss_weight: float = 0.5  # weight of the one-step offset error over the observed steps
    window_stride: int = 4  # keep every n-th window of the training pool each epoch (random phase):
    # windows sliding by one step overlap in 19 of 20 steps, so this costs little information (4 over
    # the three time scales below: about the windows per epoch that stride 2 gave one time scale)
    train_min_agents: int = 1  # training windows need this many agents
    scale_augment: tuple[float, float] = (1.0, 1.0)  # each batch's positions scaled by a factor drawn
    # log-uniformly from this range (a speed / time-scale augmentation); (1, 1) = off
    time_stretch: tuple[float, ...] = (1.0, 4 / 3, 5 / 3)  # training windows come from every file
    # resampled in time by each of these factors (data.resample_scene; 5/3 = 0.4 s -> biwi_eth's
    # 0.667 s steps): a time-scale augmentation, so a model trained at 0.4 s also knows ETH's timing;
    # (1,) = off
    val_stretch: tuple[float, ...] = (1.0,)  # the checkpoint is picked on the mean val ADE over the
    # val files resampled by each of these factors
    ema_decay: float = 0.0  # > 0: validate and ship the exponential moving average of the weights,
    # w_ema <- d w_ema + (1 - d) w after every step (Polyak averaging); 0 = the weights themselves
    train_at_test_dt: bool = False  # first resample every training file to the real time step of
    # the split's test scene (data.split_test_dt: ETH 0.667 s, the others 0.4 s; a fact of the data
    # set's documentation, not of its test tracks), then apply time_stretch
    val_at_test_dt: bool = True  # resample every val file to the real time step of the split's test
    # scene before validating (ETH split: the val files at 0.667 s steps, a proxy of the ETH timing
    # that no val file has; other splits: biwi_eth_val back at 0.4 s)
    seed: int = 0
    model_config: SRLSTMConfig = field(default_factory=SRLSTMConfig)


# --- data as tensors, packed into batches --------------------------------------------------------
@dataclass
class WindowTensors:
    history: torch.Tensor  # (M, 8, 2) float32, NaN where absent
    future: torch.Tensor  # (M, 12, 2)
    is_agent: torch.Tensor  # (M,) bool
    starts: np.ndarray  # (W,) first row of each window
    stops: np.ndarray  # (W,)
    n_agents: np.ndarray  # (W,) agents per window

    @staticmethod
    def from_batch(batch: WindowBatch) -> "WindowTensors":
        slices = batch.window_slices()
        starts = np.array([s.start for s in slices], dtype=np.int64)
        stops = np.array([s.stop for s in slices], dtype=np.int64)
        agents = np.add.reduceat(batch.is_agent.astype(np.int64), starts) if len(starts) else np.zeros(0, np.int64)
        return WindowTensors(
            history=torch.as_tensor(batch.history, dtype=torch.float32),
            future=torch.as_tensor(batch.future, dtype=torch.float32),
            is_agent=torch.as_tensor(batch.is_agent),
            starts=starts,
            stops=stops,
            n_agents=agents,
        )

    def gather(self, windows: np.ndarray):
        """Rows of the given windows, contiguous per window: history, future, is_agent, window id."""
        lengths = self.stops[windows] - self.starts[windows]
        rows = np.concatenate([np.arange(a, b) for a, b in zip(self.starts[windows], self.stops[windows])])
        wid = np.repeat(np.arange(len(windows)), lengths)
        idx = torch.as_tensor(rows)
        return self.history[idx], self.future[idx], self.is_agent[idx], torch.as_tensor(wid)


def pack_batches(order: np.ndarray, n_agents: np.ndarray, batch_agents: int) -> list[np.ndarray]:
    """Split window indices (in ``order``) into batches of at least ``batch_agents`` agents."""
    total = np.cumsum(n_agents[order])
    cuts = []
    bound = batch_agents
    for k, v in enumerate(total):
        if v >= bound:
            cuts.append(k + 1)
            bound = v + batch_agents
    return [b for b in np.split(order, cuts) if b.size]


def random_rotation(history: torch.Tensor, future: torch.Tensor, rng: np.random.Generator):
    """Rotate a whole batch about the origin by one angle ~ U(0, 2 pi): distances are kept."""
    theta = rng.uniform(0.0, 2.0 * math.pi)
    rot = torch.tensor([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]], dtype=history.dtype)
    return history @ rot.T, future @ rot.T


def loss_terms(model: SRLSTM, history, future, is_agent, window, obs_weight: float):
    """Mean Euclidean error of the agents' predicted positions (+ weighted observed one-step error)."""
    out = model(history, window)
    agents = is_agent
    fut_err = torch.linalg.vector_norm(out["future"][agents] - future[agents], dim=-1).mean()
    steps = history[:, 1:] - history[:, :-1]  # (B, 7, 2) true offsets 1..7, NaN where missing
    valid = ~torch.isnan(steps[..., 0]) & agents[:, None]
    valid[:, 0] = False  # the prediction made at step 0 has seen no motion yet
    if valid.any():
        obs_err = torch.linalg.vector_norm(out["obs_offsets"][valid] - steps[valid], dim=-1).mean()
    else:
        obs_err = fut_err.new_zeros(())
    return fut_err + obs_weight * obs_err, fut_err


# --- evaluation -------------------------------------------------------------------------------
def evaluate_model(model: SRLSTM, data: WindowTensors, max_rows: int = 4000) -> dict:
    """ADE/FDE [m] over the agents of every window, in inference mode, in chunks of windows."""
    model.eval()
    errs_a, errs_f = [], []
    rows = data.stops - data.starts
    order = np.arange(len(rows))
    chunks, acc, cur = [], 0, []
    for w in order:  # chunk by rows to bound the edge list (pairs grow with window size squared)
        cur.append(w)
        acc += rows[w] ** 2
        if acc >= max_rows * 20:
            chunks.append(np.array(cur))
            cur, acc = [], 0
    if cur:
        chunks.append(np.array(cur))
    with torch.inference_mode():
        for ch in chunks:
            hist, fut, agent, wid = data.gather(ch)
            pred = model(hist, wid)["future"]
            p, t = pred[agent].numpy(), fut[agent].numpy()
            errs_a.append(ade(p, t))
            errs_f.append(fde(p, t))
    a, f = np.concatenate(errs_a), np.concatenate(errs_f)
    return {"ade": float(a.mean()), "fde": float(f.mean()), "n": int(a.size)}


def evaluate_val(model: SRLSTM, val_sets: dict[float, WindowTensors]) -> dict:
    """Val ADE/FDE: the mean over the val files resampled by each stretch (one set: its score)."""
    scores = {k: evaluate_model(model, d) for k, d in val_sets.items()}
    if len(scores) == 1:
        return next(iter(scores.values()))
    return {
        "ade": float(np.mean([v["ade"] for v in scores.values()])),
        "fde": float(np.mean([v["fde"] for v in scores.values()])),
        "n": int(sum(v["n"] for v in scores.values())),
        "by_stretch": {f"{k:.4g}": v for k, v in scores.items()},
    }


# --- the training run -------------------------------------------------------------------------
def weights_path(model: str, split: str) -> Path:
    return WEIGHTS_DIR / f"{model}_{split}.pt"


def save_weights(model: SRLSTM, path: Path, record: dict) -> None:
    """Small shipped file: config + state dict; its JSON record beside it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"config": asdict(model.cfg), "state_dict": model.state_dict()}, path)
    path.with_suffix(".json").write_text(json.dumps(record, indent=2) + "\n")


def load_model(path: Path) -> SRLSTM:
    blob = torch.load(path, map_location="cpu", weights_only=True)
    model = SRLSTM(SRLSTMConfig(**blob["config"]))
    model.load_state_dict(blob["state_dict"])
    return model.eval()


def train(
    cfg: TrainConfig,
    out: Path | None = None,
    data_dir: str | os.PathLike | None = None,
    checkpoint: Path | None = None,
    progress: bool = True,
    max_batches: int | None = None,
    evaluate_test: bool = True,
) -> dict:
    """Train, checkpoint every epoch (resuming from ``checkpoint`` if it exists), pick the epoch
    with the lowest val ADE, save it to ``out`` with its JSON record, and score it once on test."""
    if cfg.model not in MODELS:
        raise ValueError(f"unknown model {cfg.model!r}; expected one of {', '.join(MODELS)}")
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    model_cfg = replace(cfg.model_config, refine_passes=MODELS[cfg.model])
    model = SRLSTM(model_cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    ema = copy.deepcopy(model) if cfg.ema_decay > 0 else None  # the averaged weights
    out = Path(out) if out else weights_path(cfg.model, cfg.split)
    checkpoint = Path(checkpoint) if checkpoint else out.with_suffix(".ckpt")

    test_dt = split_test_dt(cfg.split)
    train_data = WindowTensors.from_batch(load_split(cfg.split, "train", data_dir, cfg.train_min_agents, tuple(cfg.time_stretch),
                                                     test_dt if cfg.train_at_test_dt else None))
    val_dt = test_dt if cfg.val_at_test_dt else None
    val_sets = {k: WindowTensors.from_batch(load_split(cfg.split, "val", data_dir, 2, (k,), val_dt)) for k in cfg.val_stretch}

    state = {"epoch": 0, "best_val": None, "best_state": None, "log": [], "train_seconds": 0.0}
    if checkpoint.exists():
        blob = torch.load(checkpoint, map_location="cpu", weights_only=False)
        if blob["train_config"] != _jsonable(cfg):
            raise ValueError(f"{checkpoint}: checkpoint of a different training configuration; delete it or pick another --out")
        model.load_state_dict(blob["model"])
        if ema is not None:
            ema.load_state_dict(blob["ema"])
        opt.load_state_dict(blob["optimizer"])
        rng.bit_generator.state = blob["rng"]
        torch.set_rng_state(blob["torch_rng"])
        state = blob["state"]
        if progress:
            print(f"resumed from {checkpoint} after epoch {state['epoch']}")

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn(), TextColumn("{task.fields[info]}")]
    with Progress(*columns, disable=not progress) as bar:
        for epoch in range(state["epoch"], cfg.epochs):
            start = time.perf_counter()
            lr = cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1 + math.cos(math.pi * epoch / max(cfg.epochs, 1)))
            for group in opt.param_groups:
                group["lr"] = lr
            phase = int(rng.integers(cfg.window_stride))
            chosen = np.arange(phase, len(train_data.starts), cfg.window_stride)
            chosen = chosen[train_data.n_agents[chosen] > 0]
            batches = pack_batches(rng.permutation(chosen), train_data.n_agents, cfg.batch_agents)
            if max_batches is not None:
                batches = batches[:max_batches]
            task = bar.add_task(f"{cfg.model} {cfg.split} epoch {epoch + 1}/{cfg.epochs}", total=len(batches), info="")
            model.train()
            running = None
            for windows in batches:
                hist, fut, agent, wid = train_data.gather(windows)
                hist, fut = random_rotation(hist, fut, rng)
                if cfg.scale_augment != (1.0, 1.0):
                    lo, hi = np.log(cfg.scale_augment)
                    factor = float(np.exp(rng.uniform(lo, hi)))
                    hist, fut = hist * factor, fut * factor
                loss, fut_err = loss_terms(model, hist, fut, agent, wid, cfg.obs_loss_weight)
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
                opt.step()
                if ema is not None:
                    with torch.no_grad():
                        for pe, pm in zip(ema.parameters(), model.parameters()):
                            pe.lerp_(pm, 1.0 - cfg.ema_decay)  # w_ema += (1 - d) (w - w_ema)
                running = fut_err.item() if running is None else 0.98 * running + 0.02 * fut_err.item()
                bar.update(task, advance=1, info=f"train ADE {running:.3f} m")
            scored = ema if ema is not None else model  # the weights that are validated and shipped
            val = evaluate_val(scored, val_sets)
            seconds = time.perf_counter() - start
            state["train_seconds"] += seconds
            state["epoch"] = epoch + 1
            state["log"].append({"epoch": epoch + 1, "lr": lr, "train_ade": running, "val_ade": val["ade"], "val_fde": val["fde"],
                                 **({"val_by_stretch": val["by_stretch"]} if "by_stretch" in val else {}), "seconds": seconds})
            if state["best_val"] is None or val["ade"] < state["best_val"]["ade"]:
                state["best_val"] = {**val, "epoch": epoch + 1}
                state["best_state"] = {k: v.clone() for k, v in scored.state_dict().items()}
            bar.update(task, info=f"train ADE {running:.3f}  val {val['ade']:.3f}/{val['fde']:.3f} m  ({seconds:.0f} s)")
            if progress:  # one line per epoch, also where the bar cannot redraw (a log file)
                bar.console.print(f"epoch {epoch + 1}/{cfg.epochs}: lr {lr:.2e}, train ADE {running:.3f} m, "
                                  f"val ADE/FDE {val['ade']:.3f}/{val['fde']:.3f} m, {seconds:.1f} s", highlight=False)
            checkpoint.parent.mkdir(parents=True, exist_ok=True)
            torch.save(
                {"model": model.state_dict(), "ema": ema.state_dict() if ema is not None else None,
                 "optimizer": opt.state_dict(), "rng": rng.bit_generator.state,
                 "torch_rng": torch.get_rng_state(), "state": state, "train_config": _jsonable(cfg)},
                checkpoint,
            )

    model.load_state_dict(state["best_state"])
    model.eval()
    record = {
        "model": cfg.model,
        "split": cfg.split,
        "command": "ecas-mj " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv and "ecas-mj" in sys.argv[0] else None,
        "train_config": _jsonable(cfg),
        "epochs": state["epoch"],
        "chosen_epoch": state["best_val"]["epoch"],
        "seed": cfg.seed,
        "train_seconds": round(state["train_seconds"], 1),
        "torch_threads": torch.get_num_threads(),
        "val": {k: state["best_val"][k] for k in ("ade", "fde", "n", "by_stretch") if k in state["best_val"]},
        "log": state["log"],
    }
    if evaluate_test:
        for min_agents in (2, 1):
            test = WindowTensors.from_batch(load_split(cfg.split, "test", data_dir, min_agents))
            record[f"test_min_agents_{min_agents}"] = evaluate_model(model, test)
    save_weights(model, out, record)
    return record


def _jsonable(cfg: TrainConfig) -> dict:
    return json.loads(json.dumps(asdict(cfg)))
