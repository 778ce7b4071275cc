"""The store layer: fingerprints, atomic create -> write -> commit, validated open, notebook helpers.

In a notebook:
    import stores
    stores.list()                       # every store under the root
    s = stores.open("render")           # latest committed render store, verified, read-only
    print(stores.summary("points"))
    ds = stores.as_xarray("annotate")   # lazily loaded xarray.Dataset
"""

from stores.config import ENV_ROOT, store_root
from stores.errors import StoreError
from stores.fingerprint import canonical_json, fingerprint
from stores.layout import clean_stale_temporaries
from stores.notebook import as_xarray, list, open, summary, view_data
from stores.store import Store, StoreWriter, is_valid, open_store, resolve

__all__ = ["ENV_ROOT", "Store", "StoreError", "StoreWriter", "as_xarray", "canonical_json",
           "clean_stale_temporaries", "fingerprint", "is_valid", "list", "open", "open_store", "resolve",
           "store_root", "summary", "view_data"]
