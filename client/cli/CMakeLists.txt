# mugshot CLI - placeholder
