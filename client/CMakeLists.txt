# mugshot::client - placeholder until the client library lands.
add_subdirectory(cli)
