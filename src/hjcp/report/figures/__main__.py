"""``python -m hjcp.report.figures [folder]``: write the report's caption files (``caption_files``)."""

import sys

from hjcp.report.figures import CAPTIONS, write_caption_files

write_caption_files(sys.argv[1] if len(sys.argv) > 1 else CAPTIONS)
