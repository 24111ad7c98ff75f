from fem_drum.cli import main

raise SystemExit(main())
