"""Campaign reading: the campaign and the results a campaign directory holds.

Re-exported by :mod:`prognosis.campaign`.
"""

from __future__ import annotations

from os import PathLike
from pathlib import Path

import pandas as pd
import pyarrow as pa

from prognosis._campaign_build import campaign_from_spec
from prognosis._campaign_rows import STATUS_OK, failed_table
from prognosis._campaign_store import read_parts, read_spec_file
from prognosis._campaign_values import Campaign, CampaignResult, freeze
from prognosis.exceptions import CampaignError

__all__ = ["load_campaign", "load_campaign_results"]


def load_campaign(out_dir: str | PathLike[str]) -> Campaign:
    """Rebuild the campaign stored in a campaign directory.

    Parameters
    ----------
    out_dir : str or path-like
        A directory written by :func:`run_campaign`.

    Returns
    -------
    Campaign
        The campaign of its ``campaign.json``.

    Raises
    ------
    CampaignError
        If ``campaign.json`` is missing or malformed.

    Examples
    --------
    >>> try:
    ...     load_campaign("no/such/dir")
    ... except CampaignError as err:
    ...     print(err)
    no/such/dir/campaign.json: not found; expected a campaign directory written by run_campaign
    """
    return campaign_from_spec(read_spec_file(Path(out_dir))["spec"])


def load_campaign_results(out_dir: str | PathLike[str]) -> CampaignResult:
    """Read every finished part of a campaign directory into one tidy DataFrame.

    Temporary files of interrupted writes are ignored.

    Parameters
    ----------
    out_dir : str or path-like
        A directory written by :func:`run_campaign` (complete or not).

    Returns
    -------
    CampaignResult
        Spec, results sorted by ``scenario_id`` (index 0..n-1), counts, missing ids.

    Raises
    ------
    CampaignError
        If ``campaign.json`` is missing or malformed, a part cannot be read, or a
        scenario is stored twice or is not in the campaign.

    Examples
    --------
    >>> try:
    ...     load_campaign_results("no/such/dir")
    ... except CampaignError as err:
    ...     print(err)
    no/such/dir/campaign.json: not found; expected a campaign directory written by run_campaign
    """
    out = Path(out_dir)
    record = read_spec_file(out)
    spec = record["spec"]
    n = int(spec.get("n_scenarios", 0))
    tables, stored = read_parts(out, n)
    if tables:
        try:
            table = pa.concat_tables(tables, promote_options="default")
        except pa.ArrowException as err:
            raise CampaignError(f"{out}: parts have incompatible columns ({err})") from err
        # bool -> nullable boolean, so a column's dtype does not depend on failed rows
        frame = table.to_pandas(types_mapper={pa.bool_(): pd.BooleanDtype()}.get)
        frame = frame.sort_values("scenario_id", kind="stable").reset_index(drop=True)
    else:
        frame = failed_table([], "").to_pandas()
    status = frame["status"].astype(str)
    n_ok = int((status == STATUS_OK).sum())
    return CampaignResult(
        out_dir=out,
        spec=freeze(spec),
        evaluator=freeze(record.get("evaluator", {})),
        frame=frame,
        n_scenarios=n,
        n_ok=n_ok,
        n_failed=len(frame) - n_ok,
        missing=tuple(i for i in range(n) if i not in stored),
    )
