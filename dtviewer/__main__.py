from dtviewer.cli import main

raise SystemExit(main())
