from ground.cli import main

raise SystemExit(main())
