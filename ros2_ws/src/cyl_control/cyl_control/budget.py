"""
Check the memory a run or a sweep needs before it starts, against a budget.

The needs are measured costs (tracemalloc peaks on the paper scenario, rounded up): the offline
engine keeps about 1.45 kB per control tick while it runs (1.54 kB with FOPID's exact sums); a run
through the graph keeps its collector's arrays and then reads its bag back (deserialised messages,
three per tick); the batch engine streams its metrics, about 2.3 kB per robust instance (a study's
instances hold more: ``study_cluster.estimate``). The budget is ``CYL_MEMORY_BUDGET``
(bytes, or with a K, M or G suffix), by default half of this machine's memory. A need above it is
refused with a ``BudgetError``: one line naming the need, the budget and how to raise it.
"""
import os

OFFLINE_BYTES_PER_TICK = 1700  #: run_offline's peak per control tick [bytes]
GRAPH_BYTES_PER_TICK = 4000  #: a recorded or collected graph run, bag read back [bytes per tick]
BATCH_BYTES_PER_INSTANCE = 3000  #: the batch engine's streamed robust instance [bytes]
#: a study's batch instance: its own scenario and scalar controller besides the streamed state
#: (traced: 8 kB for robust, PID, computed torque, adaptive optimal) [bytes]
STUDY_INSTANCE_BYTES = 16000
#: a study's batch instance keeps its controller's arrays (``Controller.state_bytes``) this many
#: times: the scalar controller's, its columns of the batched one's, and transients
STATE_COPIES = 3
BUDGET_VARIABLE = 'CYL_MEMORY_BUDGET'
_SUFFIXES = {'K': 1 << 10, 'M': 1 << 20, 'G': 1 << 30}


class BudgetError(ValueError):
    """The work asked for needs more memory than the budget; the message says how much."""


def _size(count: float) -> str:
    for unit, scale in (('PiB', 1 << 50), ('TiB', 1 << 40), ('GiB', 1 << 30), ('MiB', 1 << 20)):
        if count >= scale:
            return f'{count / scale:.3g} {unit}'
    return f'{count / 1024:.3g} KiB'


def memory_budget() -> int:
    """Return the budget [bytes]: ``CYL_MEMORY_BUDGET``, else half the physical memory."""
    text = os.environ.get(BUDGET_VARIABLE, '').strip().upper()
    if text:
        scale = _SUFFIXES.get(text[-1], 1)
        try:
            value = float(text[:-1] if text[-1] in _SUFFIXES else text) * scale
        except ValueError:
            raise BudgetError(f'{BUDGET_VARIABLE} must be a number of bytes with an optional K, '
                              f'M or G, got {text!r}') from None
        if not value > 0:
            raise BudgetError(f'{BUDGET_VARIABLE} must be positive, got {text!r}')
        return int(value)
    return os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES') // 2


def check(needed: float, what: str) -> None:
    """Raise BudgetError when ``needed`` bytes for ``what`` exceed the budget."""
    budget = memory_budget()
    if needed > budget:
        raise BudgetError(f'{what} needs about {_size(needed)} of memory, above the budget of '
                          f'{_size(budget)} (set {BUDGET_VARIABLE} to raise it)')


def check_run(scenario, offline: bool) -> None:
    """Check one closed-loop run of ``scenario``, offline or through the graph."""
    ticks = scenario.num_ticks + 1
    per_tick = OFFLINE_BYTES_PER_TICK if offline else GRAPH_BYTES_PER_TICK
    check(ticks * per_tick, f'a run of {ticks} ticks ({scenario.duration:g} s)')


def check_sweep(instances: int) -> None:
    """Check a sweep of ``instances`` robust runs (the batch engine streams their metrics)."""
    check(instances * BATCH_BYTES_PER_INSTANCE, f'a sweep of {instances} instances')


def check_workers(workers: int) -> None:
    """Raise BudgetError when ``workers`` exceeds this machine's CPUs."""
    cpus = os.cpu_count() or 1
    if workers > cpus:
        raise BudgetError(f'--workers {workers} exceeds the {cpus} CPUs of this machine')
