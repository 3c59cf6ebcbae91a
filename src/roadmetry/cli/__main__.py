from roadmetry.cli import main

main()
