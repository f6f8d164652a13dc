import sys

from kinpred.cli import main

sys.exit(main())
