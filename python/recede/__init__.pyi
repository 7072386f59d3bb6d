from ._native import *  # noqa: F401,F403
from ._native import RecedeError as RecedeError
from typing import Any, Dict, List, Optional

def drop_study_dask(
    client: Any, path: Any, shards: int, out: Optional[Any] = None, base: Optional[Any] = None, threads: Optional[int] = None
) -> List[Dict[str, Any]]: ...
