ww_test(evidence_test evidence_test.cc LIBS wentwrong_evidence)
ww_test(evidence_sim_test evidence_sim_test.cc LIBS wentwrong_evidence
        wentwrong_sim)
