"""Robot descriptions: TOML or JSON documents in the field's vocabulary (segments, disks,
tendons, materials, loads), read into the library's models and written from them."""

from ._document import (
    build_robot as build_robot,
    describable as describable,
    describe_robot as describe_robot,
    FORMAT as FORMAT,
    is_description as is_description,
    VERSION as VERSION,
)
from ._schema import schema as schema, SCHEMA_PATH as SCHEMA_PATH
from ._tables import DescriptionError as DescriptionError
from ._toml import to_toml as to_toml
