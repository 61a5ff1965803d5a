"""How the published tables were computed (reference.md, "Published numbers"): truncate every log to
t <= T, cut all to the shortest, and take every run's error against the reference run's x_ref,
sample by sample (the real runs were sampled at different instants)."""

import numpy as np

from neuralpd.analysis.runs import CompareError


def paper_errors(
    logs: list[dict[str, np.ndarray]], reference: int, until: float
) -> tuple[list[np.ndarray], np.ndarray]:
    """Errors (n, 3) of each log against logs[reference]'s x_ref, and the reference's times (n,).

    logs: dicts with t (N,), x (N, 3), x_ref (N, 3). n = the shortest count of samples with t <= until.
    """
    masks = [log["t"] <= until for log in logs]
    n = min(int(np.count_nonzero(m)) for m in masks)
    if n == 0:
        raise CompareError(f"a log has no sample at or before t = {until:g} s")
    x_ref = logs[reference]["x_ref"][masks[reference]][:n]
    errors = [x_ref - log["x"][m][:n] for log, m in zip(logs, masks)]
    return errors, logs[reference]["t"][masks[reference]][:n]


def paper_summaries(paths: list, reference: int, until: float, spill_dir) -> tuple[list[dict], int]:
    """paper_errors' measures (metrics.summarize of each log's errors against logs[reference]'s x_ref on
    the reference's times), streamed: the logs (paths of log.mcap) are read block by block in lockstep,
    so memory holds a block of each whatever their length. Returns (summaries, samples compared)."""
    from pathlib import Path

    from neuralpd import metrics
    from neuralpd.log.reader import iter_log

    streams = [iter_log(p) for p in paths]
    buffers = [[np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))] for _ in paths]  # t, x, x_ref not yet used
    ended = [False] * len(paths)
    summaries = [metrics.StreamingSummary(Path(spill_dir) / f".paper-{i}.f64") for i in range(len(paths))]
    n = 0
    try:
        while True:
            for i, stream in enumerate(streams):  # every log at least one block ahead, or ended
                while not ended[i] and len(buffers[i][0]) < 20_000:
                    try:
                        block = next(stream)
                    except StopIteration:
                        ended[i] = True
                        break
                    keep = block.t <= until
                    cut = int(np.argmin(keep)) if not keep.all() else len(keep)  # t rises: a prefix
                    buffers[i] = [
                        np.concatenate([buffers[i][0], block.t[:cut]]),
                        np.concatenate([buffers[i][1], block.x[:cut]]),
                        np.concatenate([buffers[i][2], block.x_ref[:cut]]),
                    ]
                    if cut < len(keep):
                        ended[i] = True
            take = min(len(b[0]) for b in buffers)
            if take == 0:
                break
            t_ref, x_ref = buffers[reference][0][:take], buffers[reference][2][:take]
            for i, b in enumerate(buffers):
                summaries[i].update(x_ref - b[1][:take], t_ref)
            buffers = [[b[0][take:], b[1][take:], b[2][take:]] for b in buffers]
            n += take
        if n == 0:
            raise CompareError(f"a log has no sample at or before t = {until:g} s")
        return [s.finish() for s in summaries], n
    finally:
        for s in summaries:
            s.close()
            Path(s.spill_path).unlink(missing_ok=True)
