// What the episode store's tests share: one PostgreSQL server per test
// program (started at the first use, stopped when the program ends), a
// fresh database or SQLite file per test, and small episode records.
#pragma once

#include <memory>
#include <string>

#include "gtest/gtest.h"
#include "tests/service/store/postgres_server.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::testing {

// The program's PostgreSQL server, started (and registered to be stopped
// at exit) on the first call; fails the test when it cannot start.
PostgresServer* SharedPostgres();

// The URL of a store no other test uses: "sqlite" gives a file in a fresh
// folder, "postgresql" a new database on SharedPostgres().
std::string FreshStoreUrl(const std::string& kind);

// A finished episode's record: `steps` steps 0.1 s apart, the final
// identification of `cause`, classes SAFE, LOC, DIS, UNB.
v1::EpisodeRecord MakeRecord(const std::string& episode_id, int steps,
                             const std::string& cause,
                             const std::string& robot = "r1",
                             const std::string& site = "lab");

}  // namespace wentwrong::testing
