/* A library's cache key (pipeline/util/native.py), for libraries whose code is all generated
   (CasADi's, loaded back with casadi.external): a library copied over another's is told apart. */
const char pipeline_library_key[] = "pipeline-library-key:" PIPELINE_LIBRARY_KEY;
